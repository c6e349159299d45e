//! What a render produces: a `Frame` of named AOV layers, planar `f32`, row 0 at
//! the top. The GPU renderer and the CPU reference both fill one, so tests and
//! encoders never care which produced it.

use std::fmt;
use std::str::FromStr;

use crate::scene::Scene;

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
    Beauty,
    Steps,
    Depth,
    T,
    Normal,
    Position,
    Object,
    Residual,
    Termination,
    Shadow,
    Ao,
    ShadowSteps,
    StepsMean,
    StepsMax,
    Grad,
    Overshoot,
    Eps,
    Cost,
    Cryptomatte,
}

impl Aov {
    /// Every AOV, in the order layers are stored in a `Frame`.
    pub const ALL: [Aov; 19] = [
        Aov::Beauty,
        Aov::Steps,
        Aov::Depth,
        Aov::T,
        Aov::Normal,
        Aov::Position,
        Aov::Object,
        Aov::Residual,
        Aov::Termination,
        Aov::Shadow,
        Aov::Ao,
        Aov::ShadowSteps,
        Aov::StepsMean,
        Aov::StepsMax,
        Aov::Grad,
        Aov::Overshoot,
        Aov::Eps,
        Aov::Cost,
        Aov::Cryptomatte,
    ];

    /// The name used by `--aov`.
    pub fn name(self) -> &'static str {
        match self {
            Aov::Beauty => "beauty",
            Aov::Steps => "steps",
            Aov::Depth => "depth",
            Aov::T => "t",
            Aov::Normal => "normal",
            Aov::Position => "position",
            Aov::Object => "object",
            Aov::Residual => "residual",
            Aov::Termination => "termination",
            Aov::Shadow => "shadow",
            Aov::Ao => "ao",
            Aov::ShadowSteps => "shadow_steps",
            Aov::StepsMean => "steps_mean",
            Aov::StepsMax => "steps_max",
            Aov::Grad => "grad",
            Aov::Overshoot => "overshoot",
            Aov::Eps => "eps",
            Aov::Cost => "cost",
            Aov::Cryptomatte => "cryptomatte",
        }
    }

    /// EXR channel names, `layer.channel` as compositors read them.
    pub fn channels(self) -> &'static [&'static str] {
        match self {
            Aov::Beauty => &["R", "G", "B", "A"],
            Aov::Steps => &["steps.Y"],
            Aov::Depth => &["Z"],
            Aov::T => &["t.Y"],
            Aov::Normal => &["N.X", "N.Y", "N.Z"],
            Aov::Position => &["P.X", "P.Y", "P.Z"],
            Aov::Object => &["object.Y"],
            Aov::Residual => &["residual.Y"],
            Aov::Termination => &["termination.Y"],
            Aov::Shadow => &["shadow.Y"],
            Aov::Ao => &["ao.Y"],
            Aov::ShadowSteps => &["shadow_steps.Y"],
            Aov::StepsMean => &["steps_mean.Y"],
            Aov::StepsMax => &["steps_max.Y"],
            Aov::Grad => &["grad.Y"],
            Aov::Overshoot => &["overshoot.Y"],
            Aov::Eps => &["eps.Y"],
            Aov::Cost => &["cost.Y"],
            Aov::Cryptomatte => &[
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
        }
    }
}

impl fmt::Display for Aov {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown AOV {name:?}; valid AOVs are: {} (or default, all)", Aov::ALL.map(Aov::name).join(", "))]
pub struct UnknownAov {
    pub name: String,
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

/// A set of requested AOVs, kept in `Aov::ALL` order without repeats.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AovSet(Vec<Aov>);

impl AovSet {
    pub fn all() -> Self {
        Self(Aov::ALL.to_vec())
    }

    /// What a render writes unless told otherwise: every AOV that carries
    /// information for `scene` — shadows and AO only where they are on, the
    /// sample statistics only with more than one sample — but Cryptomatte,
    /// twelve channels that renderers write on request.
    pub fn defaults_for(scene: &Scene) -> Self {
        let shading = &scene.file.shading;
        Self::new(Aov::ALL.into_iter().filter(|aov| match aov {
            Aov::Shadow | Aov::ShadowSteps => shading.shadows.is_some(),
            Aov::Ao => shading.ao.is_some(),
            Aov::StepsMean | Aov::StepsMax => scene.file.render.spp > 1,
            Aov::Cryptomatte => false,
            _ => true,
        }))
    }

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

    pub fn contains(&self, aov: Aov) -> bool {
        self.0.contains(&aov)
    }

    pub fn iter(&self) -> impl Iterator<Item = Aov> + '_ {
        self.0.iter().copied()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// One AOV's channels, each `width * height` samples, row-major from the top row.
#[derive(Debug, Clone, PartialEq)]
pub struct AovLayer {
    pub aov: Aov,
    pub channels: Vec<Vec<f32>>,
}

/// A rendered image: every requested AOV at full resolution.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub layers: Vec<AovLayer>,
    /// Where the frame sits in the whole image: a region render's top-left
    /// pixel and the whole image's size (the EXR's data and display windows).
    pub origin: (u32, u32),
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
                channels: vec![vec![0.0; pixels]; aov.channels().len()],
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

    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    pub fn layer(&self, aov: Aov) -> Option<&AovLayer> {
        self.layers.iter().find(|layer| layer.aov == aov)
    }

    pub fn layer_mut(&mut self, aov: Aov) -> Option<&mut AovLayer> {
        self.layers.iter_mut().find(|layer| layer.aov == aov)
    }

    /// Copies `strip`, a band of rows as wide as this frame (its origin in
    /// the same image), into place; AOVs this frame lacks are skipped.
    pub fn paste_rows(&mut self, strip: &Frame) {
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
        assert_eq!(frame.named_channels().count(), 37);
    }
}
