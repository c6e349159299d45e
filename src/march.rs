//! The march of every beauty sample, as the kernel logs it for a deep
//! output (`output.deep`): per pixel and sample, the colour it adds to the
//! beauty and its filter weight, how its ray ended, and the ray parameter
//! and field value of each evaluation of its march. The renderer fills a
//! [`MarchBand`] for each row of tiles it hands out; the deep EXR writer
//! (`output::deep`) makes its samples from it.

use crate::film::Termination;

/// One evaluation of the field along a ray: where, and what it returned.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Evaluation {
    /// The ray parameter of the point evaluated.
    pub t: f32,
    /// The field's value there.
    pub field: f32,
}

/// One beauty sample of a pixel: what it adds to the beauty, and where in
/// its band its evaluations are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleMarch {
    /// The sample's premultiplied RGBA, before the pixel filter weighs it.
    pub color: [f32; 4],
    /// Its filter weight; the beauty is the weighted mean of the samples'
    /// colours (1 with one sample per pixel).
    pub weight: f32,
    /// How its march ended.
    pub termination: Termination,
    /// The object it hit, by its index in the tree; `None` for a miss.
    pub object: Option<u32>,
    first: usize,
    steps: u32,
}

impl Default for SampleMarch {
    fn default() -> Self {
        Self::new([0.0; 4], 0.0, Termination::Miss, None)
    }
}

impl SampleMarch {
    /// A sample of `color` and `weight` whose march ended so on `object`;
    /// its evaluations are given as it is recorded in a band.
    pub fn new(
        color: [f32; 4],
        weight: f32,
        termination: Termination,
        object: Option<u32>,
    ) -> Self {
        Self {
            color,
            weight,
            termination,
            object,
            first: 0,
            steps: 0,
        }
    }

    /// The evaluations its march made (its `steps`).
    pub fn steps(&self) -> u32 {
        self.steps
    }
}

/// The march of every beauty sample of a band of rows: the pixels of
/// `width` x `height` at `origin` in the image, `samples_per_pixel` each.
#[derive(Debug, Clone, PartialEq)]
pub struct MarchBand {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Where its top-left pixel sits in the whole image.
    pub origin: (u32, u32),
    /// Beauty samples of each pixel.
    pub samples_per_pixel: u32,
    samples: Vec<SampleMarch>,
    evaluations: Vec<Evaluation>,
}

impl MarchBand {
    /// A band whose samples have no march yet.
    pub fn new(width: u32, height: u32, origin: (u32, u32), samples_per_pixel: u32) -> Self {
        let count = width as usize * height as usize * samples_per_pixel as usize;
        Self {
            width,
            height,
            origin,
            samples_per_pixel,
            samples: vec![SampleMarch::default(); count],
            evaluations: Vec::new(),
        }
    }

    /// The samples of the pixel `x` columns and `y` rows from the band's
    /// top-left corner.
    pub fn pixel(&self, x: u32, y: u32) -> &[SampleMarch] {
        let spp = self.samples_per_pixel as usize;
        let at = (y as usize * self.width as usize + x as usize) * spp;
        &self.samples[at..at + spp]
    }

    /// The evaluations of `sample`, one of this band's, in march order.
    pub fn evaluations(&self, sample: &SampleMarch) -> &[Evaluation] {
        &self.evaluations[sample.first..sample.first + sample.steps as usize]
    }

    /// Records sample `k` of the pixel at (`x`, `y`) in the band: its
    /// colour, weight, ending and object, and its march's `evaluations`.
    pub fn record(
        &mut self,
        (x, y, k): (u32, u32, u32),
        mut sample: SampleMarch,
        evaluations: impl IntoIterator<Item = Evaluation>,
    ) {
        sample.first = self.evaluations.len();
        self.evaluations.extend(evaluations);
        sample.steps = (self.evaluations.len() - sample.first) as u32;
        let spp = self.samples_per_pixel as usize;
        let at = (y as usize * self.width as usize + x as usize) * spp + k as usize;
        self.samples[at] = sample;
    }

    /// Evaluations in the whole band.
    pub fn evaluation_count(&self) -> usize {
        self.evaluations.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_find_their_own_evaluations() {
        let mut band = MarchBand::new(3, 2, (10, 20), 2);
        let at = |t: f32| Evaluation { t, field: -t };
        let hit = SampleMarch::new([0.5, 0.25, 0.0, 1.0], 0.75, Termination::Hit, Some(4));
        band.record((2, 1, 1), hit, [at(0.0), at(1.0), at(1.5)]);
        band.record((0, 0, 0), SampleMarch::default(), [at(7.0)]);
        let samples = band.pixel(2, 1);
        assert_eq!(samples.len(), 2);
        assert_eq!(samples[0].steps(), 0);
        assert_eq!(samples[1].steps(), 3);
        assert_eq!(samples[1].object, Some(4));
        let ts: Vec<f32> = band.evaluations(&samples[1]).iter().map(|e| e.t).collect();
        assert_eq!(ts, [0.0, 1.0, 1.5]);
        assert_eq!(band.evaluations(&band.pixel(0, 0)[0])[0], at(7.0));
        assert_eq!(band.evaluation_count(), 4);
    }
}
