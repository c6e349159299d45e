//! What a render produces: a `Frame` of named AOV layers, planar `f32`, row 0 at
//! the top. The GPU renderer and the CPU reference both fill one, so tests and
//! encoders never care which produced it.

use std::fmt;
use std::str::FromStr;

use crate::shader::kernel as shaders;
use MissValue::{Background, Fill, MissDepth, Traced};
use SampleFilter::{Centre, Coverage, Filtered, Max, Mean, Sum};

/// How a ray's march ended, stored in the `termination` AOV as 0, 1 or 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// The ray went past the maximum distance.
    Miss = 0,
    /// The field fell below the hit threshold.
    Hit = 1,
    /// The step budget ran out first.
    OutOfSteps = 2,
}

impl Termination {
    /// The termination a `termination` AOV sample holds; `None` for any code
    /// but 0, 1 and 2.
    pub fn from_code(code: f32) -> Option<Self> {
        match code as i32 {
            0 => Some(Self::Miss),
            1 => Some(Self::Hit),
            2 => Some(Self::OutOfSteps),
            _ => None,
        }
    }
}

/// An arbitrary output variable: one named layer of the EXR.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Aov {
    /// `R G B A`: linear shaded colour premultiplied by A, the coverage.
    Beauty,
    /// `steps.Y`: SDF evaluations of the primary ray's march (an integer).
    Steps,
    /// `Z`: camera-space depth of the hit along the view axis.
    Depth,
    /// `t.Y`: the ray parameter at the last evaluation.
    T,
    /// `N.X N.Y N.Z`: world-space unit normal at the hit.
    Normal,
    /// `P.X P.Y P.Z`: world-space point where the march stopped.
    Position,
    /// `object.Y`: id of the primitive hit, in tree order; -1 on a miss.
    Object,
    /// `residual.Y`: SDF value at the last evaluation.
    Residual,
    /// `termination.Y`: how the march ended, a [`Termination`] code.
    Termination,
    /// `shadow.Y`: mean visibility of the lights, 0..1.
    Shadow,
    /// `ao.Y`: ambient occlusion, 0 (enclosed) to 1 (open).
    Ao,
    /// `shadow_steps.Y`: SDF evaluations of all the pixel's shadow rays.
    ShadowSteps,
    /// `steps_mean.Y`: mean step count over the pixel's samples.
    StepsMean,
    /// `steps_max.Y`: largest step count over the pixel's samples.
    StepsMax,
    /// `grad.Y`: length of the field's gradient at the hit; above 1 where the
    /// field overstates distances.
    Grad,
    /// `overshoot.Y`: steps of the primary ray from outside a surface to inside it.
    Overshoot,
    /// `eps.Y`: the hit threshold in force at the last evaluation.
    Eps,
    /// `cost.Y`: every SDF evaluation of the pixel (marches, normals, shadows, AO).
    Cost,
    /// `evals.Y`: leaf primitives evaluated over the primary ray's march:
    /// what its steps cost, where a culled union evaluates a few children.
    Evals,
    /// `CryptoObject00`..`02`: Cryptomatte v1.1 (id, coverage) ranks.
    Cryptomatte,
}

/// What an AOV holds where the centre ray misses or runs out of steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MissValue {
    /// The march's own value, as on a hit.
    Traced,
    /// This value in every channel.
    Fill(f32),
    /// `render.miss_depth`.
    MissDepth,
    /// The background: drawn (opaque) or transparent black.
    Background,
}

/// How an AOV comes from the pixel's samples when `spp` > 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleFilter {
    /// Weighted by the pixel filter over every sample.
    Filtered,
    /// The primary ray's through the pixel's centre, never averaged.
    Centre,
    /// The mean over the samples.
    Mean,
    /// The largest over the samples.
    Max,
    /// The sum over the centre ray and every sample.
    Sum,
    /// Each object's filtered share of the samples.
    Coverage,
}

/// Where the kernel writes an AOV: its first vec4 plane, in the kernel's
/// order (trace.wgsl's layout comment), and its first float there; the
/// channels follow, four to a plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct PlaneSlot {
    /// Index of the first vec4 plane.
    pub plane: usize,
    /// Index of the first float within that plane, 0..4.
    pub float: usize,
}

/// Everything about one AOV, in one row of `AOVS`: the film, the
/// renderer's planes, the EXR writer and the README's table all read it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AovSpec {
    /// The AOV the row describes.
    pub aov: Aov,
    /// The name used by `--aov`.
    pub name: &'static str,
    /// EXR channel names, `layer.channel` as compositors read them.
    pub channels: &'static [&'static str],
    /// The kernel's AOV group (an AOV_GROUP_* bit) that asks for it; 0 for
    /// the plane every dispatch writes.
    pub(crate) group: u32,
    /// Where the kernel writes it; `None` for the beauty, in its image.
    pub(crate) plane: Option<PlaneSlot>,
    /// What it holds where the centre ray misses or runs out of steps.
    pub miss: MissValue,
    /// How the pixel's samples combine into it.
    pub samples: SampleFilter,
    /// Whether `--half` may store it as 16-bit floats: its precision is a
    /// matter of taste, where every other AOV is data (counts, ids,
    /// positions) and stays float32.
    pub half: bool,
}

const fn at(plane: usize, float: usize) -> Option<PlaneSlot> {
    Some(PlaneSlot { plane, float })
}

/// One AOV's row of `AOVS`.
#[allow(clippy::too_many_arguments)]
const fn spec(
    aov: Aov,
    name: &'static str,
    channels: &'static [&'static str],
    group: u32,
    plane: Option<PlaneSlot>,
    miss: MissValue,
    samples: SampleFilter,
) -> AovSpec {
    AovSpec {
        aov,
        name,
        channels,
        group,
        plane,
        miss,
        samples,
        half: false,
    }
}

/// Every AOV, in `Aov` order, which is the order of a `Frame`'s layers.
pub const AOVS: [AovSpec; 20] = [
    AovSpec {
        half: true,
        ..spec(
            Aov::Beauty,
            "beauty",
            &["R", "G", "B", "A"],
            shaders::TRACE_AOV_GROUP_BEAUTY,
            None,
            Background,
            Filtered,
        )
    },
    spec(
        Aov::Steps,
        "steps",
        &["steps.Y"],
        0,
        at(0, 0),
        Traced,
        Centre,
    ),
    spec(
        Aov::Depth,
        "depth",
        &["Z"],
        shaders::TRACE_AOV_GROUP_SURFACE,
        at(1, 3),
        MissDepth,
        Centre,
    ),
    spec(Aov::T, "t", &["t.Y"], 0, at(0, 2), Traced, Centre),
    AovSpec {
        half: true,
        ..spec(
            Aov::Normal,
            "normal",
            &["N.X", "N.Y", "N.Z"],
            shaders::TRACE_AOV_GROUP_SURFACE,
            at(1, 0),
            Fill(0.0),
            Centre,
        )
    },
    spec(
        Aov::Position,
        "position",
        &["P.X", "P.Y", "P.Z"],
        shaders::TRACE_AOV_GROUP_POSITION,
        at(2, 0),
        Fill(0.0),
        Centre,
    ),
    spec(
        Aov::Object,
        "object",
        &["object.Y"],
        shaders::TRACE_AOV_GROUP_POSITION,
        at(2, 3),
        Fill(-1.0),
        Centre,
    ),
    spec(
        Aov::Residual,
        "residual",
        &["residual.Y"],
        0,
        at(0, 3),
        Traced,
        Centre,
    ),
    spec(
        Aov::Termination,
        "termination",
        &["termination.Y"],
        0,
        at(0, 1),
        Traced,
        Centre,
    ),
    spec(
        Aov::Shadow,
        "shadow",
        &["shadow.Y"],
        shaders::TRACE_AOV_GROUP_LIGHTING,
        at(3, 0),
        Fill(0.0),
        Centre,
    ),
    spec(
        Aov::Ao,
        "ao",
        &["ao.Y"],
        shaders::TRACE_AOV_GROUP_LIGHTING,
        at(3, 1),
        Fill(0.0),
        Centre,
    ),
    spec(
        Aov::ShadowSteps,
        "shadow_steps",
        &["shadow_steps.Y"],
        shaders::TRACE_AOV_GROUP_LIGHTING,
        at(3, 2),
        Fill(0.0),
        Centre,
    ),
    spec(
        Aov::StepsMean,
        "steps_mean",
        &["steps_mean.Y"],
        shaders::TRACE_AOV_GROUP_SAMPLES,
        at(4, 0),
        Traced,
        Mean,
    ),
    spec(
        Aov::StepsMax,
        "steps_max",
        &["steps_max.Y"],
        shaders::TRACE_AOV_GROUP_SAMPLES,
        at(4, 1),
        Traced,
        Max,
    ),
    spec(
        Aov::Grad,
        "grad",
        &["grad.Y"],
        shaders::TRACE_AOV_GROUP_DIAGNOSTICS,
        at(5, 0),
        Fill(0.0),
        Centre,
    ),
    spec(
        Aov::Overshoot,
        "overshoot",
        &["overshoot.Y"],
        shaders::TRACE_AOV_GROUP_DIAGNOSTICS,
        at(5, 1),
        Traced,
        Centre,
    ),
    spec(
        Aov::Eps,
        "eps",
        &["eps.Y"],
        shaders::TRACE_AOV_GROUP_DIAGNOSTICS,
        at(5, 2),
        Traced,
        Centre,
    ),
    spec(
        Aov::Cost,
        "cost",
        &["cost.Y"],
        shaders::TRACE_AOV_GROUP_DIAGNOSTICS,
        at(5, 3),
        Traced,
        Sum,
    ),
    spec(
        Aov::Evals,
        "evals",
        &["evals.Y"],
        shaders::TRACE_AOV_GROUP_SAMPLES,
        at(4, 2),
        Traced,
        Centre,
    ),
    spec(
        Aov::Cryptomatte,
        "cryptomatte",
        &[
            "CryptoObject00.R",
            "CryptoObject00.G",
            "CryptoObject00.B",
            "CryptoObject00.A",
            "CryptoObject01.R",
            "CryptoObject01.G",
            "CryptoObject01.B",
            "CryptoObject01.A",
            "CryptoObject02.R",
            "CryptoObject02.G",
            "CryptoObject02.B",
            "CryptoObject02.A",
        ],
        shaders::TRACE_AOV_GROUP_CRYPTOMATTE,
        at(6, 0),
        Fill(0.0),
        Coverage,
    ),
];

impl Aov {
    /// Every AOV, in the order layers are stored in a `Frame`.
    pub const ALL: [Aov; 20] = {
        let mut all = [Aov::Beauty; 20];
        let mut i = 0;
        while i < all.len() {
            all[i] = AOVS[i].aov;
            i += 1;
        }
        all
    };

    /// Its row of `AOVS`.
    pub fn spec(self) -> &'static AovSpec {
        const TABLE: &[AovSpec] = &AOVS;
        &TABLE[self as usize]
    }

    /// The name used by `--aov`.
    pub fn name(self) -> &'static str {
        self.spec().name
    }

    /// EXR channel names, `layer.channel` as compositors read them.
    pub fn channels(self) -> &'static [&'static str] {
        self.spec().channels
    }
}

impl fmt::Display for Aov {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An AOV name that `--aov` does not know; its message lists the valid
/// ones and suggests the nearest.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown AOV {name:?}; valid AOVs are: {} (or default, all){}", Aov::ALL.map(Aov::name).join(", "), suggestion(name, Aov::ALL.map(Aov::name).into_iter().chain(["default", "all"])))]
pub struct UnknownAov {
    /// The name as given.
    pub name: String,
}

/// `; did you mean `x`?` for the name among `names` nearest `name`, or
/// nothing where none is near.
pub(crate) fn suggestion<'a>(name: &str, names: impl IntoIterator<Item = &'a str>) -> String {
    crate::suggest::nearest(name, names)
        .map_or_else(String::new, |near| format!("; did you mean `{near}`?"))
}

impl FromStr for Aov {
    type Err = UnknownAov;

    fn from_str(name: &str) -> Result<Self, Self::Err> {
        Aov::ALL
            .into_iter()
            .find(|aov| aov.name() == name)
            .ok_or_else(|| UnknownAov {
                name: name.to_owned(),
            })
    }
}

/// The AOVs a render writes unless `--aov` says otherwise.
pub const DEFAULT_AOVS: [Aov; 7] = [
    Aov::Beauty,
    Aov::Steps,
    Aov::Depth,
    Aov::Normal,
    Aov::Object,
    Aov::Termination,
    Aov::Cryptomatte,
];

/// A set of requested AOVs, kept in `Aov::ALL` order without repeats.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AovSet(Vec<Aov>);

impl AovSet {
    /// Every AOV.
    pub fn all() -> Self {
        Self(Aov::ALL.to_vec())
    }

    /// What a render writes unless told otherwise, small for batch frames:
    /// the beauty, the step count, depth, normals, object ids, how each ray
    /// ended (the mask of the pixels whose surface AOVs come from a hit)
    /// and Cryptomatte: 8.2 MB for `examples/lit.toml` at 960x540, where
    /// every AOV the scene gives meaning to took 17.0 MB (BENCHMARKS.md,
    /// "The default AOVs"). The diagnostics trace their own AOVs whatever a
    /// file holds; `all` asks for every AOV.
    pub fn defaults() -> Self {
        Self::new(DEFAULT_AOVS)
    }

    /// The set of `aovs`, sorted, each once.
    pub fn new(aovs: impl IntoIterator<Item = Aov>) -> Self {
        let mut list: Vec<Aov> = aovs.into_iter().collect();
        list.sort();
        list.dedup();
        Self(list)
    }

    /// Parses a comma-separated list such as `steps,depth`; `default`
    /// stands for `defaults` and `all` for every AOV, so `default,cryptomatte`
    /// adds one to the usual set.
    pub fn parse_list(list: &str, defaults: &AovSet) -> Result<Self, UnknownAov> {
        let mut aovs = Vec::new();
        for name in list.split(',').map(str::trim).filter(|n| !n.is_empty()) {
            match name {
                "default" => aovs.extend(defaults.iter()),
                "all" => aovs.extend(Aov::ALL),
                _ => aovs.push(name.parse()?),
            }
        }
        Ok(Self::new(aovs))
    }

    /// Whether `aov` is in the set.
    pub fn contains(&self, aov: Aov) -> bool {
        self.0.contains(&aov)
    }

    /// The AOVs in `Aov::ALL` order.
    pub fn iter(&self) -> impl Iterator<Item = Aov> + '_ {
        self.0.iter().copied()
    }

    /// Whether the set holds no AOV.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// One AOV's channels, each `width * height` samples, row-major from the top row.
#[derive(Debug, Clone, PartialEq)]
pub struct AovLayer {
    /// The AOV; its channels are [`Aov::channels`].
    pub aov: Aov,
    /// One `Vec` per channel, in [`Aov::channels`] order.
    pub channels: Vec<Vec<f32>>,
}

/// A rendered image: every requested AOV at full resolution.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// One layer per requested AOV, in `Aov::ALL` order.
    pub layers: Vec<AovLayer>,
    /// Where the frame sits in the whole image: a region render's top-left
    /// pixel, x from the left and y from the top (the EXR's data window).
    pub origin: (u32, u32),
    /// The whole image's width and height (the EXR's display window); `(width,
    /// height)` unless this is a region.
    pub display: (u32, u32),
}

impl Frame {
    /// A frame holding `aovs`, every sample zero.
    pub fn zeroed(width: u32, height: u32, aovs: &AovSet) -> Self {
        let pixels = width as usize * height as usize;
        let layers = aovs
            .iter()
            .map(|aov| AovLayer {
                aov,
                // Each channel its own zeroed allocation: cloning one (as
                // `vec![vec![0.0; n]; k]` does) writes every page of the copies.
                channels: (0..aov.channels().len())
                    .map(|_| vec![0.0; pixels])
                    .collect(),
            })
            .collect();
        Self {
            width,
            height,
            layers,
            origin: (0, 0),
            display: (width, height),
        }
    }

    /// `width * height`.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// The layer of `aov`, if the frame holds it.
    pub fn layer(&self, aov: Aov) -> Option<&AovLayer> {
        self.layers.iter().find(|layer| layer.aov == aov)
    }

    /// The layer of `aov`, mutably.
    pub fn layer_mut(&mut self, aov: Aov) -> Option<&mut AovLayer> {
        self.layers.iter_mut().find(|layer| layer.aov == aov)
    }

    /// Copies `strip`, a band of rows as wide as this frame (its origin in
    /// the same image), into place; AOVs this frame lacks are skipped.
    pub(crate) fn paste_rows(&mut self, strip: &Frame) {
        debug_assert_eq!((strip.width, strip.origin.0), (self.width, self.origin.0));
        let start = (strip.origin.1 - self.origin.1) as usize * self.width as usize;
        for layer in &strip.layers {
            let Some(target) = self.layer_mut(layer.aov) else {
                continue;
            };
            for (dst, src) in target.channels.iter_mut().zip(&layer.channels) {
                dst[start..start + src.len()].copy_from_slice(src);
            }
        }
    }

    /// A channel by its EXR name, e.g. `"steps.Y"` or `"R"`.
    pub fn channel(&self, name: &str) -> Option<&[f32]> {
        self.layers.iter().find_map(|layer| {
            let index = layer.aov.channels().iter().position(|c| *c == name)?;
            Some(layer.channels[index].as_slice())
        })
    }

    /// Every channel as `(exr name, samples)`, in layer order.
    pub fn named_channels(&self) -> impl Iterator<Item = (&'static str, &[f32])> {
        self.layers.iter().flat_map(|layer| {
            layer
                .aov
                .channels()
                .iter()
                .copied()
                .zip(layer.channels.iter().map(Vec::as_slice))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aov_names_round_trip() {
        for aov in Aov::ALL {
            assert_eq!(aov.name().parse::<Aov>(), Ok(aov));
        }
    }

    #[test]
    fn aov_list_sorts_and_dedups() {
        let none = AovSet::new([]);
        let set = AovSet::parse_list("depth, steps,depth", &none).unwrap();
        assert_eq!(set.iter().collect::<Vec<_>>(), vec![Aov::Steps, Aov::Depth]);
        let defaults = AovSet::new([Aov::Beauty, Aov::Steps]);
        let set = AovSet::parse_list("cryptomatte,default", &defaults).unwrap();
        assert_eq!(
            set.iter().collect::<Vec<_>>(),
            vec![Aov::Beauty, Aov::Steps, Aov::Cryptomatte]
        );
        assert_eq!(AovSet::parse_list("all", &none).unwrap(), AovSet::all());
    }

    #[test]
    fn unknown_aov_lists_valid_names() {
        let err = AovSet::parse_list("steps,nromal", &AovSet::all()).unwrap_err();
        assert_eq!(err.name, "nromal");
        assert!(err.to_string().contains("normal"), "{err}");
    }

    #[test]
    fn channel_lookup_by_exr_name() {
        let mut frame = Frame::zeroed(2, 1, &AovSet::all());
        frame.layer_mut(Aov::Normal).unwrap().channels[1][1] = 0.5;
        assert_eq!(frame.channel("N.Y"), Some(&[0.0, 0.5][..]));
        assert_eq!(frame.named_channels().count(), 38);
    }

    #[test]
    fn every_row_of_the_table_is_its_aov() {
        for (index, spec) in AOVS.iter().enumerate() {
            assert_eq!(spec.aov as usize, index, "{}", spec.name);
        }
    }
}
