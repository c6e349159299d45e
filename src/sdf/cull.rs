//! Culling in the field: a union of many children costs what a point's
//! nearest few cost, not all of them.
//!
//! A union of many children that share a few structures is compiled to
//! data instead of straight code: each child's parameters become a record of the scene-data image,
//! evaluated by one generated function per structure, and the children are
//! found through a world grid built on the host from each child's proven
//! bounding ball (`bounds.rs`). Each cell lists the children that may decide
//! the fold anywhere in it, in child order, and holds a certificate `F`: a
//! lower bound, at every point of the cell, of every child it does not
//! list. The field evaluates the listed children and checks the certificate;
//! where it fails (a point outside the grid past what the bound covers, or
//! a cell whose estimate was wrong) it falls back to a walk of every child
//! that skips, one by one, only children whose bound proves them irrelevant.
//!
//! Culling never changes the value: a child is left out only where its
//! lower bound leaves the fold bit for bit as it is. The culled union folds
//! with `vkm_union_by_id`, which is order-free, so any subset in any order
//! gives the left fold's value and id once every left-out child is strictly
//! above the result (the lower id wins a tie, and ids grow in tree order).
//! Smooth and chamfered folds are not associative, so a child's bound
//! could decide for it only against the running value at its place in the
//! fold; they stay straight code, every child evaluated (on lavapipe a
//! per-child skip is a masked branch that saves nothing).
//!
//! The CPU reference evaluates the same records, cells and walks with the
//! same f32 arithmetic (`eval`), so parity and the `evals` AOV stay real
//! checks.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use glam::{DVec3, UVec3, Vec2, Vec3};

use super::bounds::Bound;
use super::eval::Field;
use super::scene_ops::vkm_union_by_id;

/// Texels per row of the scene-data image.
pub const DATA_WIDTH: usize = 4096;
/// Slots of a culled fold's header in the parameter block, after its own.
pub(crate) const HEADER_SLOTS: usize = 4;
/// A union compiles to data from this many data children on (`render.cull
/// = "auto"`): below it straight code renders faster on lavapipe, where a
/// loop over a cell's list costs what about two hundred primitives of
/// straight code cost (BENCHMARKS.md, "Scenes of many objects").
pub(crate) const MIN_DATA_CHILDREN: usize = 256;
/// The most structures one culled fold evaluates: each adds its function to
/// every candidate's evaluation on a device that runs branches as masks.
pub(crate) const MAX_STRUCTURES: usize = 8;
/// Cells per data child the grid aims at, and the most cells of one grid.
const CELLS_PER_CHILD: f64 = 4.0;
const MAX_CELLS: f64 = 65_536.0;
/// The most children one cell lists; past it the certificate is the next
/// child's bound.
const MAX_LIST: usize = 8;
/// The most nodes a cell's search takes off its queue before the lowest
/// bound still queued becomes the certificate: children of one place
/// (identical copies) would otherwise be searched in full for every cell.
const MAX_SEARCH: usize = 32 * MAX_LIST;
/// A cell listing more children than this is split into `SUBCELLS`^3
/// sub-cells with lists of their own.
const REFINE_ABOVE: usize = 2;
/// Sub-cells along each axis of a split cell.
pub(crate) const SUBCELLS: usize = 4;
/// How far the grid reaches past the children's balls, as a share of their
/// largest extent: points near the children but outside their box are the
/// march's most frequent ones after those among them.
const MARGIN: f64 = 0.25;

/// How a culled fold evaluates its children: structure only, so the kernel
/// depends on it and not on the values.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CullPlan {
    /// The first of the fold's [`HEADER_SLOTS`] in the block.
    pub header: usize,
    /// Children evaluated as straight code every time (a union's unbounded
    /// ones and those of rare structures), by index.
    pub always: Vec<usize>,
    /// Children evaluated as data, in child order.
    pub data: Vec<DataChild>,
    /// The structures of the data children.
    pub structures: Vec<Structure>,
    /// The largest Lipschitz bound of the always children.
    pub always_lipschitz: f32,
}

/// A child evaluated from a record of the scene-data image.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct DataChild {
    /// Its index among the fold's children.
    pub child: usize,
    /// Its structure, an index of [`CullPlan::structures`].
    pub structure: usize,
    /// Its first parameter slot in the block.
    pub first_slot: usize,
    /// Its first object id.
    pub first_object: u32,
    /// The compiler's Lipschitz bound of its field, for the host's estimate
    /// of the fold's value over a cell.
    pub lipschitz: f32,
}

/// The shape of a data child's subtree: what its leaf function computes.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Structure {
    /// The generated WGSL of its leaf function's body (see `compile.rs`),
    /// which is also what tells structures apart.
    pub code: String,
    /// Parameter slots of each record.
    pub slots: usize,
    /// Leaf primitives one evaluation evaluates (for the `evals` AOV).
    pub primitives: u32,
}

impl CullPlan {
    /// Texels a record loads: the widest structure's slots.
    pub fn record_texels(&self) -> usize {
        self.structures.iter().map(|s| s.slots).max().unwrap_or(0)
    }
}

/// A data child's entry, as cells and walks hold it: (1/growth, structure,
/// record's first texel, first object id).
fn entry(inv_growth: f32, structure: usize, record: usize, object: u32) -> [f32; 4] {
    [inv_growth, structure as f32, record as f32, object as f32]
}

/// A ball's bound at `p`: (|p - c| - R) / G where the promise holds, and
/// below every value where it does not.
fn ball_gap(centre: Vec3, radius: f32, inv_growth: f32, p: Vec3) -> f32 {
    let s = (p - centre).length();
    if s >= radius {
        (s - radius) * inv_growth
    } else {
        -f32::MAX
    }
}

/// A box's gap at `p`, over the largest growth of what it holds; below
/// every value inside it, where a child's field may be negative.
fn box_gap(low: Vec3, high: Vec3, inv_growth: f32, p: Vec3) -> f32 {
    let gap = (low - p).max(p - high).max(Vec3::ZERO).length();
    if gap > 0.0 {
        gap * inv_growth
    } else {
        -f32::MAX
    }
}

/// The scene-data texels of one culled union and the values of its header.
pub(crate) struct Built {
    pub header: [[f32; 4]; HEADER_SLOTS],
    pub texels: Vec<[f32; 4]>,
    pub summary: Summary,
}

/// What `check` and `--stats` say of a culled union.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Summary {
    /// Children evaluated as data.
    pub children: usize,
    /// Of those, the ones whose values give no bound (listed everywhere).
    pub unbounded: usize,
    /// Distinct structures among them.
    pub structures: usize,
    /// The grid's cells along x, y and z.
    pub dims: [u32; 3],
    /// Cells split into sub-cells.
    pub split: usize,
    /// Children listed over all cells.
    pub listed: usize,
    /// Nodes of the fallback walk.
    pub nodes: usize,
    /// Scene-data texels it uses.
    pub texels: usize,
}

/// A cell's children, by index, and its certificate.
type CellList = (Vec<usize>, f32);

/// What `build` needs of a data child: its ball (none where its values give
/// no finite bound) and its value at the ball's centre.
pub(crate) struct ChildBound {
    pub bound: Option<Bound>,
    pub value_at_centre: f32,
}

/// The host's estimate of the fold's value over a cell from its always
/// children: each gives its value at the cell's centre and its Lipschitz
/// bound.
pub(crate) type AlwaysEstimate<'a> = dyn Fn(Vec3) -> f32 + 'a;

/// Builds the texels of a culled union whose first texel in the image will
/// be `base`: records, grid cells and their lists, and the fallback walk (a
/// tree of the children's balls).
pub(crate) fn build(
    plan: &CullPlan,
    params: &[[f32; 4]],
    bounds: &[ChildBound],
    always: &AlwaysEstimate<'_>,
    base: usize,
) -> Built {
    let always_lipschitz = plan.always_lipschitz;
    let mut texels: Vec<[f32; 4]> = Vec::new();
    // Records: each data child's slots, as the block holds them.
    let mut records = Vec::with_capacity(plan.data.len());
    for child in &plan.data {
        records.push(base + texels.len());
        let slots = plan.structures[child.structure].slots;
        texels.extend_from_slice(&params[child.first_slot..child.first_slot + slots]);
    }
    let balls: Vec<Ball> = plan
        .data
        .iter()
        .zip(bounds)
        .zip(&records)
        .map(|((child, bound), record)| Ball::new(child, bound, *record))
        .collect();

    let grid = Grid::covering(&balls);
    let slack = grid.slack(&balls);
    let tree = Tree::build(&balls);

    // Cells, their sub-cells where a cell lists more than a few children,
    // then the lists.
    let list = |(low, high): (DVec3, DVec3)| {
        let (mut listed, certificate) =
            list_cell(&tree, &balls, low, high, always, always_lipschitz);
        listed.sort_unstable();
        (listed, round_down(certificate - f64::from(slack)))
    };
    let cells_base = base + texels.len();
    let cell_count = grid.cell_count();
    let mut cells: Vec<CellList> = (0..cell_count).map(|i| list(grid.cell_box(i))).collect();
    let refined = refine(&mut cells, &grid, &balls, &list);
    texels.resize(texels.len() + cell_count, [0.0; 4]);
    let mut lists: Vec<[f32; 4]> = Vec::new();
    let mut subcell_texels: Vec<[f32; 4]> = Vec::new();
    let subcells_base = cells_base + cell_count;
    let lists_base = subcells_base + refined.len() * SUBCELLS.pow(3);
    let record = |(listed, certificate): &(Vec<usize>, f32), lists: &mut Vec<[f32; 4]>| {
        let start = lists_base + lists.len();
        lists.extend(listed.iter().map(|&i| balls[i].entry));
        [*certificate, start as f32, listed.len() as f32, -1.0]
    };
    let mut next_refined = refined.iter().peekable();
    for (index, cell) in cells.iter().enumerate() {
        texels[cells_base - base + index] = match next_refined.next_if(|(i, _)| *i == index) {
            Some((_, subcells)) => {
                let first = subcells_base + subcell_texels.len();
                for subcell in subcells {
                    subcell_texels.push(record(subcell, &mut lists));
                }
                [0.0, 0.0, 0.0, first as f32]
            }
            None => record(cell, &mut lists),
        };
    }
    texels.extend(subcell_texels);
    let lists_len = lists.len();
    texels.extend(lists);

    // The fallback walk.
    let walk_base = base + texels.len();
    tree.write(&balls, &mut texels, base);
    let walk_end = base + texels.len();
    // A record read past the last one stays inside the image.
    texels.extend(std::iter::repeat_n([0.0; 4], plan.record_texels()));

    let growth = balls
        .iter()
        .filter(|b| b.bounded())
        .fold(1.0f32, |g, b| g.max((1.0 / b.inv_growth()).next_up()));
    let origin = grid.origin.as_vec3();
    let high = grid.high();
    let header = [
        [origin.x, origin.y, origin.z, grid.inv_cell],
        [
            grid.dims.x as f32,
            grid.dims.y as f32,
            grid.dims.z as f32,
            cells_base as f32,
        ],
        [high.x, high.y, high.z, walk_base as f32],
        [walk_end as f32, growth, 0.0, slack],
    ];
    let summary = Summary {
        children: balls.len(),
        unbounded: balls.iter().filter(|b| !b.bounded()).count(),
        structures: plan.structures.len(),
        dims: grid.dims.to_array(),
        split: refined.len(),
        listed: lists_len,
        nodes: (walk_end - walk_base) / 2,
        texels: texels.len(),
    };
    Built {
        header,
        texels,
        summary,
    }
}

/// The cells to split, by index, with their sub-cells' lists: cells among
/// the children that list more than a few of them, where splitting shortens
/// the lists. A split cell's own list is emptied.
fn refine(
    cells: &mut [CellList],
    grid: &Grid,
    balls: &[Ball],
    list: &impl Fn((DVec3, DVec3)) -> CellList,
) -> Vec<(usize, Vec<CellList>)> {
    let mut refined: Vec<(usize, Vec<CellList>)> = Vec::new();
    for (index, (listed, _)) in cells.iter_mut().enumerate() {
        // Only cells among the children: far from them a point's nearest
        // few change slowly, and finer cells would only repeat the lists.
        let (low, high) = grid.cell_box(index);
        let among = listed
            .iter()
            .any(|&i| balls[i].lowest_over(low, high) == f64::NEG_INFINITY);
        if listed.len() > REFINE_ABOVE && among {
            // Children piled in one place list as many in every sub-cell:
            // a split that does not shorten the diagonal's lists is none.
            let diagonal = 1 + SUBCELLS + SUBCELLS * SUBCELLS;
            let probed: usize = (0..SUBCELLS)
                .map(|i| list(grid.subcell_box(index, i * diagonal)).0.len())
                .sum();
            if 4 * probed >= 3 * SUBCELLS * listed.len() {
                continue;
            }
            let subcells = (0..SUBCELLS.pow(3))
                .map(|k| list(grid.subcell_box(index, k)))
                .collect();
            listed.clear();
            refined.push((index, subcells));
        }
    }
    refined
}

/// `value` rounded towards -inf to an f32 (a certificate may only shrink).
fn round_down(value: f64) -> f32 {
    if value.is_nan() {
        return -f32::MAX;
    }
    let rounded = value as f32;
    if f64::from(rounded) > value {
        rounded.next_down()
    } else {
        rounded
    }
}

/// A data child as the host sees it: its ball in f32 as the kernel tests it
/// (an infinite radius where it has no bound), and its entry.
struct Ball {
    centre: Vec3,
    radius: f32,
    entry: [f32; 4],
    /// The child's value at its centre, and its Lipschitz bound.
    value: f32,
    lipschitz: f32,
}

impl Ball {
    fn new(child: &DataChild, bound: &ChildBound, record: usize) -> Self {
        let (centre, radius, growth) = match bound.bound {
            Some(b) => {
                // Rounded outwards, as bounds::bounding_sphere does: the
                // centre's move goes into the radius.
                let centre = b.centre().as_vec3();
                let exact = b.radius() + (b.centre() - centre.as_dvec3()).length();
                let mut radius = exact as f32;
                if f64::from(radius) < exact {
                    radius = radius.next_up();
                }
                let mut inv_growth = (1.0 / b.growth()) as f32;
                if f64::from(inv_growth) > 1.0 / b.growth() {
                    inv_growth = inv_growth.next_down();
                }
                (centre, radius, inv_growth)
            }
            None => (Vec3::ZERO, f32::INFINITY, 1.0),
        };
        Self {
            centre,
            radius,
            entry: entry(growth, child.structure, record, child.first_object),
            value: bound.value_at_centre,
            lipschitz: child.lipschitz.max(1.0),
        }
    }

    fn bounded(&self) -> bool {
        self.radius.is_finite() && self.centre.is_finite()
    }

    fn inv_growth(&self) -> f32 {
        self.entry[0]
    }

    /// The lowest value of the ball's bound over a box, in f64; -inf where
    /// the box reaches into the ball.
    fn lowest_over(&self, low: DVec3, high: DVec3) -> f64 {
        if !self.bounded() {
            return f64::NEG_INFINITY;
        }
        let c = self.centre.as_dvec3();
        let gap = (low - c).max(c - high).max(DVec3::ZERO).length();
        let radius = f64::from(self.radius);
        if gap < radius {
            f64::NEG_INFINITY
        } else {
            (gap - radius) * f64::from(self.inv_growth())
        }
    }

    /// The host's estimate of the child's largest value over a box.
    fn highest_over(&self, low: DVec3, high: DVec3) -> f64 {
        if !self.bounded() || !self.value.is_finite() {
            return f64::INFINITY;
        }
        let c = self.centre.as_dvec3();
        let far = (c - low).abs().max((high - c).abs()).length();
        f64::from(self.value) + f64::from(self.lipschitz) * far
    }
}

/// A uniform grid over the children's balls.
struct Grid {
    origin: DVec3,
    cell: f64,
    inv_cell: f32,
    dims: UVec3,
}

impl Grid {
    fn covering(balls: &[Ball]) -> Self {
        let (mut low, mut high) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for ball in balls.iter().filter(|b| b.bounded()) {
            let c = ball.centre.as_dvec3();
            let r = f64::from(ball.radius);
            low = low.min(c - r);
            high = high.max(c + r);
        }
        if !low.is_finite() || !high.is_finite() {
            return Self {
                origin: DVec3::ZERO,
                cell: 1.0,
                inv_cell: 1.0,
                dims: UVec3::ONE,
            };
        }
        let grow = DVec3::splat(MARGIN * (high - low).max_element());
        let (low, high) = (low - grow, high + grow);
        let extent = (high - low).max(DVec3::splat(
            1e-6 * (1.0 + high.abs().max(low.abs()).max_element()),
        ));
        let target = (CELLS_PER_CHILD * balls.len() as f64).clamp(1.0, MAX_CELLS);
        let cells = |h: f64| {
            (extent / h)
                .ceil()
                .max(DVec3::ONE)
                .to_array()
                .iter()
                .product::<f64>()
        };
        // The cell size whose count is nearest the target from above.
        let (mut small, mut large) = (extent.max_element() * 1e-4, extent.max_element());
        for _ in 0..60 {
            let mid = (small * large).sqrt();
            if cells(mid) > target {
                small = mid;
            } else {
                large = mid;
            }
        }
        let inv_cell = (1.0 / large) as f32;
        // The kernel divides by the f32 reciprocal: the host uses its cells.
        let cell = 1.0 / f64::from(inv_cell);
        let dims = (extent / cell).ceil().max(DVec3::ONE).as_uvec3();
        // Round the origin down so every ball lies inside the f32 box.
        let origin = low.as_vec3().as_dvec3().min(low);
        let origin = DVec3::new(
            f64::from(round_down(origin.x)),
            f64::from(round_down(origin.y)),
            f64::from(round_down(origin.z)),
        );
        let mut grid = Self {
            origin,
            cell,
            inv_cell,
            dims,
        };
        // One more cell where rounding left the far side short.
        let far = grid.high().as_dvec3();
        grid.dims += UVec3::new(
            u32::from(far.x < high.x),
            u32::from(far.y < high.y),
            u32::from(far.z < high.z),
        );
        grid
    }

    fn cell_count(&self) -> usize {
        (self.dims.x * self.dims.y * self.dims.z) as usize
    }

    /// The far corner of the box the kernel clamps points into.
    fn high(&self) -> Vec3 {
        let high = self.origin + self.dims.as_dvec3() * self.cell;
        Vec3::new(
            -round_down(-high.x),
            -round_down(-high.y),
            -round_down(-high.z),
        )
    }

    /// Cell `index`'s box (x fastest, then y, then z), widened by a hair
    /// for the kernel's rounding of a point to its cell.
    fn cell_box(&self, index: usize) -> (DVec3, DVec3) {
        let nx = self.dims.x as usize;
        let ny = self.dims.y as usize;
        let at = DVec3::new(
            (index % nx) as f64,
            ((index / nx) % ny) as f64,
            (index / (nx * ny)) as f64,
        );
        let hair = self.cell * 1e-4;
        (
            self.origin + at * self.cell - hair,
            self.origin + (at + 1.0) * self.cell + hair,
        )
    }

    /// Sub-cell `k` (x fastest) of cell `index`'s box, widened likewise.
    fn subcell_box(&self, index: usize, k: usize) -> (DVec3, DVec3) {
        let (low, _) = self.cell_box(index);
        let low = low + self.cell * 1e-4;
        let at = DVec3::new(
            (k % SUBCELLS) as f64,
            ((k / SUBCELLS) % SUBCELLS) as f64,
            (k / (SUBCELLS * SUBCELLS)) as f64,
        );
        let size = self.cell / SUBCELLS as f64;
        let hair = self.cell * 1e-4;
        (low + at * size - hair, low + (at + 1.0) * size + hair)
    }

    /// How far below a bound a child's f32 value may fall by rounding.
    fn slack(&self, balls: &[Ball]) -> f32 {
        let reach = self
            .origin
            .abs()
            .max((self.origin + self.dims.as_dvec3() * self.cell).abs())
            .max_element();
        let radius = balls
            .iter()
            .filter(|b| b.bounded())
            .map(|b| f64::from(b.radius))
            .fold(0.0, f64::max);
        (1e-5 * (1.0 + reach + radius)) as f32
    }
}

/// A binary tree of the children's balls: the host's search for a cell's
/// list, and the kernel's fallback walk of a union.
struct Tree {
    nodes: Vec<Node>,
}

enum Node {
    Leaf(usize),
    Inner {
        low: Vec3,
        high: Vec3,
        inv_growth: f32,
        children: [usize; 2],
    },
}

impl Tree {
    fn build(balls: &[Ball]) -> Self {
        let mut tree = Self { nodes: Vec::new() };
        let mut order: Vec<usize> = (0..balls.len()).collect();
        if !order.is_empty() {
            tree.split(balls, &mut order);
        }
        tree
    }

    /// Builds the subtree of `members`; returns its node.
    fn split(&mut self, balls: &[Ball], members: &mut [usize]) -> usize {
        if let [only] = members {
            self.nodes.push(Node::Leaf(*only));
            return self.nodes.len() - 1;
        }
        let (mut low, mut high) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        let (mut c_low, mut c_high) = (low, high);
        let mut inv_growth = 1.0f32;
        for &m in members.iter() {
            let b = &balls[m];
            low = low.min(b.centre - b.radius);
            high = high.max(b.centre + b.radius);
            c_low = c_low.min(b.centre);
            c_high = c_high.max(b.centre);
            inv_growth = inv_growth.min(b.inv_growth());
        }
        // Round the box outwards: its gap must stay below every member's.
        let low = low.to_array().map(f32::next_down);
        let high = high.to_array().map(f32::next_up);
        let spread = c_high - c_low;
        let axis = if spread.x >= spread.y && spread.x >= spread.z {
            0
        } else if spread.y >= spread.z {
            1
        } else {
            2
        };
        members.sort_by(|a, b| {
            balls[*a].centre[axis]
                .partial_cmp(&balls[*b].centre[axis])
                .unwrap_or(Ordering::Equal)
                .then(a.cmp(b))
        });
        let index = self.nodes.len();
        self.nodes.push(Node::Leaf(usize::MAX));
        let (left, right) = members.split_at_mut(members.len() / 2);
        let left = self.split(balls, left);
        let right = self.split(balls, right);
        self.nodes[index] = Node::Inner {
            low: Vec3::from_array(low),
            high: Vec3::from_array(high),
            inv_growth,
            children: [left, right],
        };
        index
    }

    /// The lowest bound over the box (low, high) of any child under `node`:
    /// -inf where the box reaches into the node's box, as it may then
    /// reach into a child's ball.
    fn lowest_over(&self, node: usize, balls: &[Ball], low: DVec3, high: DVec3) -> f64 {
        match &self.nodes[node] {
            Node::Leaf(ball) => balls[*ball].lowest_over(low, high),
            Node::Inner {
                low: node_low,
                high: node_high,
                inv_growth,
                ..
            } => {
                let gap = (node_low.as_dvec3() - high)
                    .max(low - node_high.as_dvec3())
                    .max(DVec3::ZERO)
                    .length();
                if gap > 0.0 {
                    gap * f64::from(*inv_growth)
                } else {
                    f64::NEG_INFINITY
                }
            }
        }
    }

    /// The kernel's walk of a union: nodes depth first, two texels each;
    /// an inner node (low, -1/growth), (high, next node past its subtree); a
    /// leaf (centre, radius), its entry.
    fn write(&self, balls: &[Ball], texels: &mut Vec<[f32; 4]>, base: usize) {
        if !self.nodes.is_empty() {
            self.write_node(0, balls, texels, base);
        }
    }

    fn write_node(&self, node: usize, balls: &[Ball], texels: &mut Vec<[f32; 4]>, base: usize) {
        match &self.nodes[node] {
            Node::Leaf(ball) => {
                let b = &balls[*ball];
                texels.push([b.centre.x, b.centre.y, b.centre.z, b.radius]);
                texels.push(b.entry);
            }
            Node::Inner {
                low,
                high,
                inv_growth,
                children,
            } => {
                let at = texels.len();
                texels.push([low.x, low.y, low.z, -inv_growth]);
                texels.push([high.x, high.y, high.z, 0.0]);
                for &child in children {
                    self.write_node(child, balls, texels, base);
                }
                texels[at + 1][3] = (base + texels.len()) as f32;
            }
        }
    }
}

/// A node of the best-first search, by the lowest bound it may hold.
struct Queued {
    lowest: f64,
    node: usize,
}

impl PartialEq for Queued {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Queued {}
impl PartialOrd for Queued {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Queued {
    // Reversed: the heap pops the lowest bound first, then the lower node.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .lowest
            .total_cmp(&self.lowest)
            .then(other.node.cmp(&self.node))
    }
}

/// The children a cell lists and its certificate: the lowest bound, over
/// the cell, of every child it leaves out (+inf when it lists all). The
/// list runs until that bound passes the host's estimate of the union's
/// highest value over the cell; the estimate only decides how long the
/// list is, never whether the kernel's result is exact.
fn list_cell(
    tree: &Tree,
    balls: &[Ball],
    low: DVec3,
    high: DVec3,
    always: &AlwaysEstimate<'_>,
    always_lipschitz: f32,
) -> (Vec<usize>, f64) {
    let centre = 0.5 * (low + high);
    let half = 0.5 * (high - low).length();
    let mut estimate =
        f64::from(always(centre.as_vec3())) + f64::from(always_lipschitz.max(1.0)) * half;
    if estimate.is_nan() {
        estimate = f64::INFINITY;
    }
    let margin = |estimate: f64| 1e-4 * (1.0 + estimate.abs()) + half * 0.25;
    let mut listed = Vec::new();
    let mut queue = BinaryHeap::new();
    if !tree.nodes.is_empty() {
        queue.push(Queued {
            lowest: f64::NEG_INFINITY,
            node: 0,
        });
    }
    let mut pops = 0;
    while let Some(Queued { lowest, node }) = queue.pop() {
        // Everything still queued is at least `lowest`: the certificate.
        pops += 1;
        let enough = lowest >= estimate + margin(estimate);
        if enough || listed.len() == MAX_LIST || pops > MAX_SEARCH {
            return (listed, lowest);
        }
        match &tree.nodes[node] {
            Node::Leaf(ball) => {
                let b = &balls[*ball];
                estimate = estimate.min(b.highest_over(low, high));
                listed.push(*ball);
            }
            Node::Inner { children, .. } => {
                for &child in children {
                    queue.push(Queued {
                        lowest: tree.lowest_over(child, balls, low, high),
                        node: child,
                    });
                }
            }
        }
    }
    (listed, f64::INFINITY)
}

/// The kernel's arithmetic for a culled union at `p` (`scene_cull_N` of the
/// generated code), from the value of its always children folded (`None`
/// when it has none), with `leaf` evaluating the data child of an entry.
pub(crate) fn eval(
    plan: &CullPlan,
    field: Field<'_>,
    always: Option<Vec2>,
    p: Vec3,
    leaf: &mut dyn FnMut([f32; 4]) -> Vec2,
) -> Vec2 {
    let h = &field.params[plan.header..plan.header + HEADER_SLOTS];
    let texel = |i: u32| field.data[i as usize];
    let origin = Vec3::new(h[0][0], h[0][1], h[0][2]);
    let inv_cell = h[0][3];
    let dims = UVec3::new(h[1][0] as u32, h[1][1] as u32, h[1][2] as u32);
    let high = Vec3::new(h[2][0], h[2][1], h[2][2]);
    let (walk_base, walk_end) = (h[2][3] as u32, h[3][0] as u32);
    let (growth, slack) = (h[3][1], h[3][3]);

    let q = p.max(origin).min(high);
    let at = (q - origin) * inv_cell;
    let cell = at.max(Vec3::ZERO).as_uvec3().min(dims - UVec3::ONE);
    let top = texel(h[1][3] as u32 + (cell.z * dims.y + cell.y) * dims.x + cell.x);
    let n = SUBCELLS as u32;
    let sub = ((at - cell.as_vec3()) * n as f32)
        .max(Vec3::ZERO)
        .as_uvec3()
        .min(UVec3::splat(n - 1));
    let record = if top[3] >= 0.0 {
        texel(top[3] as u32 + (sub.z * n + sub.y) * n + sub.x)
    } else {
        top
    };
    let (start, end) = (record[1] as u32, record[1] as u32 + record[2] as u32);
    let mut acc = always.unwrap_or(Vec2::new(f32::INFINITY, -1.0));
    for i in start..end {
        acc = vkm_union_by_id(acc, leaf(texel(i)));
    }
    // Outside the grid's box the cell's bound grows with the distance.
    let out = (p - q).length() / growth;
    let certificate = if record[0] > 0.0 && out > 0.0 {
        (out * out + record[0] * record[0]).sqrt() - slack
    } else {
        record[0]
    };
    if acc.x < certificate {
        return acc;
    }
    let mut i = walk_base;
    while i < walk_end {
        let (a, b) = (texel(i), texel(i + 1));
        let is_leaf = a[3] >= 0.0;
        let lower = if is_leaf {
            ball_gap(Vec3::new(a[0], a[1], a[2]), a[3], b[0], p)
        } else {
            box_gap(
                Vec3::new(a[0], a[1], a[2]),
                Vec3::new(b[0], b[1], b[2]),
                -a[3],
                p,
            )
        };
        if lower - slack > acc.x {
            i = if is_leaf { i + 2 } else { b[3] as u32 };
            continue;
        }
        if is_leaf {
            acc = vkm_union_by_id(acc, leaf(b));
        }
        i += 2;
    }
    acc
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let [x, y, z] = self.dims.map(|n| n as usize);
        write!(
            f,
            "a culled union of {} children as data ({} structure{}{}): a {x}x{y}x{z} grid ({} cells split), {:.2} children listed per cell, a walk of {} nodes where a cell's bound fails; {} texels of scene data",
            self.children,
            self.structures,
            if self.structures == 1 { "" } else { "s" },
            match self.unbounded {
                0 => String::new(),
                n => format!(", {n} unbounded"),
            },
            self.split,
            self.listed as f64 / (x * y * z + self.split * (SUBCELLS.pow(3) - 1)) as f64,
            self.nodes,
            self.texels,
        )
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;
    use crate::scene::Scene;
    use crate::sdf::compile::{CompiledScene, Ir};
    use crate::sdf::eval::{eval, eval_counting};

    /// Deterministic numbers in [0, 1) (xorshift32).
    struct Rng(u32);

    impl Rng {
        fn unit(&mut self) -> f32 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 17;
            self.0 ^= self.0 << 5;
            (self.0 >> 8) as f32 / (1u32 << 24) as f32
        }

        fn range(&mut self, low: f32, high: f32) -> f32 {
            low + (high - low) * self.unit()
        }
    }

    /// A union of `n` children of four structures scattered in a box
    /// (spheres, boxes, rotated tori and rounded boxes) over a ground
    /// plane; `overlap` packs them so they interpenetrate; `cull` is the
    /// `render.cull` setting.
    fn scattered(n: usize, seed: u32, overlap: bool, cull: &str) -> CompiledScene {
        let mut rng = Rng(seed);
        let spread = if overlap { 1.5 } else { 6.0 };
        let mut children =
            vec!["{ type = \"plane\", normal = [0.0, 1.0, 0.0], offset = 0.5 }".to_owned()];
        for i in 0..n {
            let [x, y, z] = [
                rng.range(-spread, spread),
                rng.range(-0.5, 2.0),
                rng.range(-spread, spread),
            ];
            let r = rng.range(0.05, 0.4);
            children.push(match i % 4 {
                0 => format!("{{ type = \"sphere\", radius = {r}, center = [{x}, {y}, {z}] }}"),
                1 => format!(
                    "{{ type = \"box\", size = [{r}, {}, {}], center = [{x}, {y}, {z}] }}",
                    2.0 * r,
                    0.5 * r
                ),
                2 => format!(
                    "{{ type = \"translate\", offset = [{x}, {y}, {z}], child = {{ type = \"rotate\", euler = [{}, 20.0, 0.0], child = {{ type = \"torus\", major_radius = {r}, minor_radius = {} }} }} }}",
                    rng.range(0.0, 90.0),
                    0.3 * r
                ),
                _ => format!(
                    "{{ type = \"round-box\", size = [{r}, {r}, {r}], radius = {}, center = [{x}, {y}, {z}] }}",
                    0.2 * r
                ),
            });
        }
        let text = format!(
            "version = 1\n[render]\ncull = \"{}\"\n[object]\ntype = \"union\"\nchildren = [\n{}\n]\n",
            cull,
            children.join(",\n")
        );
        Scene::parse(&text, "scattered.toml")
            .unwrap_or_else(|err| panic!("{err}"))
            .compiled()
            .clone()
    }

    /// The tree with every union folding every child in straight code.
    fn unculled(ir: &Ir) -> Ir {
        match ir {
            Ir::Primitive { .. } => ir.clone(),
            Ir::Combine {
                op, slot, children, ..
            } => Ir::Combine {
                op: *op,
                slot: *slot,
                children: children.iter().map(unculled).collect(),
                cull: None,
            },
            Ir::Warp { op, slot, child } => Ir::Warp {
                op: *op,
                slot: *slot,
                child: Box::new(unculled(child)),
            },
            Ir::Shell { op, slot, child } => Ir::Shell {
                op: *op,
                slot: *slot,
                child: Box::new(unculled(child)),
            },
        }
    }

    /// Points among the children, near the grid and far from it.
    fn points(rng: &mut Rng, count: usize) -> Vec<Vec3> {
        (0..count)
            .map(|i| {
                let reach = [2.0, 8.0, 40.0][i % 3];
                Vec3::new(
                    rng.range(-reach, reach),
                    rng.range(-1.0, reach),
                    rng.range(-reach, reach),
                )
            })
            .collect()
    }

    #[track_caller]
    fn assert_exact(scene: &CompiledScene, seed: u32) -> (u32, u32) {
        assert_eq!(scene.culled.len(), 1, "the union is culled");
        let straight = unculled(&scene.ir);
        let (mut culled_evals, mut all_evals) = (0, 0);
        for p in points(&mut Rng(seed), 4000) {
            let fast = eval_counting(&scene.ir, scene.field(), p, &mut culled_evals);
            let slow = eval_counting(&straight, scene.field(), p, &mut all_evals);
            assert_eq!(
                fast.to_array().map(f32::to_bits),
                slow.to_array().map(f32::to_bits),
                "at {p}: culled {fast} against every child's {slow}"
            );
        }
        (culled_evals, all_evals)
    }

    #[test]
    fn a_culled_union_is_the_union_of_every_child_bit_for_bit() {
        let counts: Vec<(u32, u32)> = [(16, 1), (100, 2), (700, 3)]
            .into_iter()
            .map(|(n, seed)| assert_exact(&scattered(n, seed, false, "always"), seed))
            .collect();
        // What a point costs follows the few children near it: seven times
        // the children cost less than twice the evaluations.
        let [_, (hundred, _), (seven_hundred, all)] = counts[..] else {
            unreachable!()
        };
        assert!(seven_hundred < 2 * hundred, "{counts:?}");
        assert!(seven_hundred * 50 < all, "{counts:?}");
    }

    #[test]
    fn interpenetrating_children_are_exact_too() {
        let scene = scattered(300, 7, true, "always");
        assert_exact(&scene, 7);
    }

    #[test]
    fn children_piled_in_one_place_are_exact_and_built_quickly() {
        let text = format!(
            "version = 1\n[object]\ntype = \"union\"\n{}",
            "[[object.children]]\ntype = \"sphere\"\nradius = 1.0\n".repeat(2000)
        );
        let scene = Scene::parse(&text, "pile.toml").unwrap();
        let scene = scene.compiled();
        let straight = unculled(&scene.ir);
        for p in points(&mut Rng(11), 500) {
            assert_eq!(
                eval(&scene.ir, scene.field(), p),
                eval(&straight, scene.field(), p)
            );
        }
        // Splitting cells inside a pile shortens no list, so they stay whole.
        assert!(scene.culled[0].texels < 64 * 2000, "{:?}", scene.culled[0]);
    }

    #[test]
    fn structures_are_few_and_unbounded_children_are_code() {
        let scene = scattered(64, 5, false, "always");
        let summary = &scene.culled[0];
        assert_eq!(summary.children, 64);
        assert_eq!(summary.structures, 4);
        let Ir::Combine {
            cull: Some(plan), ..
        } = &scene.ir
        else {
            panic!("the root is a culled union");
        };
        // The plane has no bound: it is evaluated at every point.
        assert_eq!(plan.always, [0]);
        assert_eq!(
            plan.structures
                .iter()
                .map(|s| s.primitives)
                .collect::<Vec<_>>(),
            [1, 1, 1, 1]
        );
    }

    #[test]
    fn a_small_union_stays_straight_code_unless_told() {
        let scene = scattered(MIN_DATA_CHILDREN - 2, 9, false, "auto");
        assert!(scene.culled.is_empty());
        assert!(scene.data.is_empty());
        assert_eq!(
            scattered(MIN_DATA_CHILDREN, 9, false, "auto").culled.len(),
            1
        );
        assert_eq!(scattered(2, 9, false, "always").culled.len(), 1);
    }
}
