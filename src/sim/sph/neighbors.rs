//! Neighbour search on a uniform cell grid of side = kernel support / `CELLS_PER_RADIUS`,
//! rebuilt every step by a counting sort (PHYSICS.md §2 "Neighbour search"): cost linear in
//! the particle count.

use nalgebra::SVector;

/// Cells per search radius: 1 gives cells of the full support and 3^D cells visited (16 % of
/// 3-D candidates are neighbours); 2 gives half cells and 5^D visited (27 %); 3, 7^D (33 %).
/// The search reads the candidates from a cell-ordered copy of the positions, a row of
/// cells at a time. Measured on the 2-core machine, the 3-D dam break (312 797 particles),
/// alternating runs, interactions ms per step: 2 gives 641 (median of 4) against 1's 661;
/// 3 gives 643 against 2's 625 (of 3).
pub const CELLS_PER_RADIUS: usize = 2;

/// Particles binned into cubic cells of side `cell`, each cell's members contiguous.
#[derive(Debug, Clone)]
pub struct CellGrid<const D: usize> {
    cell: f64,
    origin: [f64; D],
    shape: [usize; D],
    /// `order[start[c]..start[c + 1]]` are the particles in cell c.
    start: Vec<u32>,
    order: Vec<u32>,
    cell_of: Vec<u32>,
    /// The positions `build` binned, in cell order (`sorted[k]` is particle `order[k]`'s):
    /// the search reads candidates from here, contiguously, a row of cells at a time.
    sorted: Vec<SVector<f64, D>>,
    /// Cells holding at least one marked particle (see `mark`).
    marked: Vec<bool>,
}

impl<const D: usize> Default for CellGrid<D> {
    fn default() -> Self {
        CellGrid {
            cell: 1.0,
            origin: [0.0; D],
            shape: [1; D],
            start: vec![0, 0],
            order: Vec::new(),
            cell_of: Vec::new(),
            sorted: Vec::new(),
            marked: vec![false],
        }
    }
}

impl<const D: usize> CellGrid<D> {
    /// Bins `positions` into cells of side `cell` covering [lo, hi]; particles outside are
    /// clamped into the border cells (still found, by true distance, just more slowly).
    pub fn build(&mut self, positions: &[SVector<f64, D>], cell: f64, lo: [f64; D], hi: [f64; D]) {
        self.cell = cell;
        self.origin = lo;
        let mut total = 1usize;
        for d in 0..D {
            self.shape[d] = (((hi[d] - lo[d]) / cell).ceil() as usize).max(1);
            total *= self.shape[d];
        }
        self.start.clear();
        self.start.resize(total + 1, 0);
        self.cell_of.clear();
        for p in positions {
            let c = self.cell_index(p);
            self.cell_of.push(c as u32);
            self.start[c + 1] += 1;
        }
        for c in 0..total {
            self.start[c + 1] += self.start[c];
        }
        self.order.clear();
        self.order.resize(positions.len(), 0);
        let mut fill: Vec<u32> = self.start[..total].to_vec();
        for (i, &c) in self.cell_of.iter().enumerate() {
            let slot = &mut fill[c as usize];
            self.order[*slot as usize] = i as u32;
            *slot += 1;
        }
        self.sorted.clear();
        self.sorted
            .extend(self.order.iter().map(|&i| positions[i as usize]));
    }

    /// Marks the cells that hold a particle for which `pred` is true.
    pub fn mark(&mut self, pred: impl Fn(usize) -> bool) {
        self.marked.clear();
        self.marked.resize(self.start.len() - 1, false);
        for (i, &c) in self.cell_of.iter().enumerate() {
            if pred(i) {
                self.marked[c as usize] = true;
            }
        }
    }

    /// Whether any cell searched around x holds a marked particle.
    pub fn marked_near(&self, x: &SVector<f64, D>) -> bool {
        let mut found = false;
        self.visit_rows(x, |first, last| {
            found = self
                .marked
                .get(first..=last)
                .is_some_and(|m| m.contains(&true));
            !found
        });
        found
    }

    /// Calls `f(first cell, last cell)` for each row (along axis 0) of the block of cells
    /// searched around x, in cell order, until it returns false: a row's cells are adjacent
    /// in cell order, so its particles are one contiguous run of `order`.
    #[inline]
    fn visit_rows(&self, x: &SVector<f64, D>, mut f: impl FnMut(usize, usize) -> bool) {
        let c = self.coords(x);
        let mut lo = [0usize; D];
        let mut hi = [0usize; D];
        for d in 0..D {
            lo[d] = c[d].saturating_sub(CELLS_PER_RADIUS);
            hi[d] = (c[d] + CELLS_PER_RADIUS).min(self.shape[d] - 1);
        }
        let mut cur = lo;
        loop {
            let mut row = 0;
            for d in (1..D).rev() {
                row = row * self.shape[d] + cur[d];
            }
            row *= self.shape[0];
            if !f(row + lo[0], row + hi[0]) {
                return;
            }
            // Next row of the block.
            let mut d = 1;
            loop {
                if d >= D {
                    return;
                }
                if cur[d] < hi[d] {
                    cur[d] += 1;
                    break;
                }
                cur[d] = lo[d];
                d += 1;
            }
        }
    }

    /// Particle indices in cell order (the order `build` sorted them into).
    pub fn order(&self) -> &[u32] {
        &self.order
    }

    fn coords(&self, p: &SVector<f64, D>) -> [usize; D] {
        let mut c = [0usize; D];
        for d in 0..D {
            let x = ((p[d] - self.origin[d]) / self.cell).floor();
            c[d] = if x.is_nan() || x < 0.0 {
                0
            } else {
                (x as usize).min(self.shape[d] - 1)
            };
        }
        c
    }

    fn cell_index(&self, p: &SVector<f64, D>) -> usize {
        let c = self.coords(p);
        let mut idx = 0;
        for d in (0..D).rev() {
            idx = idx * self.shape[d] + c[d];
        }
        idx
    }

    /// Calls `f(j, r_ij, |r_ij|)` for every particle j with 0 < |x − r_j| < radius, where
    /// r_ij = x − r_j (so a particle is not its own neighbour). `radius` must not exceed
    /// `CELLS_PER_RADIUS` cell sides. `positions` are those the grid was built from: the
    /// search reads its cell-ordered copy of them.
    #[inline]
    pub fn for_each_neighbor(
        &self,
        x: &SVector<f64, D>,
        positions: &[SVector<f64, D>],
        radius: f64,
        f: impl FnMut(usize, SVector<f64, D>, f64),
    ) {
        self.for_each_within(x, positions, radius, false, f)
    }

    /// As `for_each_neighbor`, with particles exactly at x included when `coincident`.
    #[inline]
    pub fn for_each_within(
        &self,
        x: &SVector<f64, D>,
        positions: &[SVector<f64, D>],
        radius: f64,
        coincident: bool,
        mut f: impl FnMut(usize, SVector<f64, D>, f64),
    ) {
        debug_assert_eq!(
            positions.len(),
            self.sorted.len(),
            "a grid of other positions"
        );
        let r2max = radius * radius;
        self.visit_rows(x, |first, last| {
            let (a, b) = (self.start[first] as usize, self.start[last + 1] as usize);
            for (k, xj) in self.sorted[a..b].iter().enumerate() {
                let rij = x - xj;
                let r2 = rij.norm_squared();
                if r2 < r2max && (r2 > 0.0 || coincident) {
                    f(self.order[a + k] as usize, rij, r2.sqrt());
                }
            }
            true
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference: brute force over all pairs. Measure: the neighbour sets of every particle
    /// of a jittered 2-D cloud. Expect: identical.
    #[test]
    fn grid_finds_exactly_the_brute_force_neighbours() {
        let mut pts = Vec::new();
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..500 {
            pts.push(SVector::<f64, 2>::new(rnd() * 1.3 - 0.1, rnd()));
        }
        let radius = 0.07;
        let mut grid = CellGrid::<2>::default();
        grid.build(
            &pts,
            radius / CELLS_PER_RADIUS as f64,
            [0.0, 0.0],
            [1.0, 1.0],
        );
        for (i, p) in pts.iter().enumerate() {
            let mut found = Vec::new();
            grid.for_each_neighbor(p, &pts, radius, |j, _, _| found.push(j));
            found.sort();
            let want: Vec<usize> = (0..pts.len())
                .filter(|&j| j != i && (p - pts[j]).norm() < radius)
                .collect();
            assert_eq!(found, want, "particle {i}");
        }
    }
}
