//! A uniform grid over a point set for ball queries that must return exactly what a
//! linear scan returns: the first `nsample` indices, in index order, of the points
//! whose squared distance to the centre is below `r2` (the same f32 expression).
//!
//! The scan over a whole 1,024-point cloud for every prefix centroid of every sample was
//! a serial hot spot of batch grouping; the grid visits only the cells the ball's
//! bounding box overlaps, tests the candidates with the scan's own predicate, and sorts
//! the hits by index, so the result is identical.

use nalgebra::Point3;

/// Cells per axis at most: bounds the grid's memory for widely spread clouds (cells then
/// grow beyond the radius, which only adds candidates).
const MAX_CELLS_PER_AXIS: usize = 32;

/// Points bucketed by cell, compressed-row style: `order[start[c]..start[c + 1]]` are
/// the indices of the points in cell `c`, ascending.
pub(super) struct PointGrid {
    min: [f32; 3],
    max: [f32; 3],
    inv_cell: f32,
    dims: [usize; 3],
    start: Vec<u32>,
    order: Vec<u32>,
}

impl PointGrid {
    /// A grid for ball queries of radius up to `radius` over `points` (finite).
    pub(super) fn new(points: &[Point3<f32>], radius: f32) -> Self {
        let mut min = [f32::INFINITY; 3];
        let mut max = [f32::NEG_INFINITY; 3];
        for p in points {
            for d in 0..3 {
                min[d] = min[d].min(p[d]);
                max[d] = max[d].max(p[d]);
            }
        }
        if points.is_empty() {
            min = [0.0; 3];
            max = [0.0; 3];
        }
        let extent = (0..3).map(|d| max[d] - min[d]).fold(0f32, f32::max);
        let cell = radius
            .max(extent / MAX_CELLS_PER_AXIS as f32)
            .max(f32::MIN_POSITIVE);
        let inv_cell = 1.0 / cell;
        let dims = [0, 1, 2].map(|d| {
            (((max[d] - min[d]) * inv_cell) as usize + 1).clamp(1, MAX_CELLS_PER_AXIS + 1)
        });
        let mut grid = Self {
            min,
            max,
            inv_cell,
            dims,
            start: Vec::new(),
            order: Vec::new(),
        };
        let cells = dims[0] * dims[1] * dims[2];
        let cell_of: Vec<usize> = points.iter().map(|p| grid.cell_of(p)).collect();
        let mut count = vec![0u32; cells + 1];
        for &c in &cell_of {
            count[c + 1] += 1;
        }
        for c in 0..cells {
            count[c + 1] += count[c];
        }
        let mut fill = count.clone();
        let mut order = vec![0u32; points.len()];
        // Points are visited in index order, so each cell's list is ascending.
        for (i, &c) in cell_of.iter().enumerate() {
            order[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        grid.start = count;
        grid.order = order;
        grid
    }

    fn axis_cell(&self, d: usize, x: f32) -> usize {
        let v = ((x - self.min[d]) * self.inv_cell).floor();
        if v <= 0.0 {
            0
        } else {
            (v as usize).min(self.dims[d] - 1)
        }
    }

    fn cell_of(&self, p: &Point3<f32>) -> usize {
        let [x, y, z] = [0, 1, 2].map(|d| self.axis_cell(d, p[d]));
        (z * self.dims[1] + y) * self.dims[0] + x
    }

    /// Appends to `out` the first `nsample` indices (ascending) of `points` (the set the
    /// grid was built on) with `(p - centre).norm_squared() < r2`, where `radius` is
    /// `sqrt(r2)` (any radius works; cells of the grid's radius visit the fewest).
    pub(super) fn ball(
        &self,
        points: &[Point3<f32>],
        centre: &Point3<f32>,
        radius: f32,
        r2: f32,
        nsample: usize,
        out: &mut Vec<u32>,
    ) {
        if nsample == 0 {
            return;
        }
        // A point inside the ball has every coordinate within the radius; the margin
        // covers rounding of the squared distance. Cell indices are monotone in the
        // coordinate, so every such point lies in the visited range.
        let reach = radius * 1.001 + 1e-6;
        let mut lo = [0usize; 3];
        let mut hi = [0usize; 3];
        for d in 0..3 {
            if centre[d] + reach < self.min[d] || centre[d] - reach > self.max[d] {
                return;
            }
            lo[d] = self.axis_cell(d, centre[d] - reach);
            hi[d] = self.axis_cell(d, centre[d] + reach);
        }
        let from = out.len();
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                let row = (z * self.dims[1] + y) * self.dims[0];
                let (a, b) = (
                    self.start[row + lo[0]] as usize,
                    self.start[row + hi[0] + 1] as usize,
                );
                for &i in &self.order[a..b] {
                    if (points[i as usize] - centre).norm_squared() < r2 {
                        out.push(i);
                    }
                }
            }
        }
        out[from..].sort_unstable();
        out.truncate(from + nsample.min(out.len() - from));
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn scan(points: &[Point3<f32>], c: &Point3<f32>, r2: f32, n: usize) -> Vec<u32> {
        let mut out = Vec::new();
        for (i, p) in points.iter().enumerate() {
            if out.len() >= n {
                break;
            }
            if (p - c).norm_squared() < r2 {
                out.push(i as u32);
            }
        }
        out
    }

    #[test]
    fn grid_balls_equal_the_linear_scan() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for (n, extent, radius) in [(1024, 0.05f32, 0.03f32), (300, 0.5, 0.02), (64, 0.05, 0.06)] {
            let pts: Vec<Point3<f32>> = (0..n)
                .map(|_| {
                    Point3::new(
                        rng.random_range(-extent..extent),
                        rng.random_range(-extent..extent),
                        rng.random_range(-extent..extent),
                    )
                })
                .collect();
            let grid = PointGrid::new(&pts, radius);
            let r2 = radius * radius;
            for t in 0..400 {
                // Centres on points (exact ties at distance 0), near and far outside.
                let c = if t % 3 == 0 {
                    pts[t % n]
                } else {
                    let e = 2.0 * extent;
                    Point3::new(
                        rng.random_range(-e..e),
                        rng.random_range(-e..e),
                        rng.random_range(-e..e),
                    )
                };
                for nsample in [1, 8, 64, n] {
                    let mut got = vec![7u32];
                    grid.ball(&pts, &c, radius, r2, nsample, &mut got);
                    assert_eq!(got[0], 7, "appends");
                    assert_eq!(&got[1..], &scan(&pts, &c, r2, nsample)[..]);
                }
            }
        }
    }

    #[test]
    fn grid_handles_degenerate_sets() {
        let same = vec![Point3::new(0.1f32, 0.1, 0.1); 5];
        let grid = PointGrid::new(&same, 0.03);
        let mut out = Vec::new();
        grid.ball(&same, &same[0], 0.03, 0.0009, 3, &mut out);
        assert_eq!(out, vec![0, 1, 2]);
        let empty: Vec<Point3<f32>> = Vec::new();
        let grid = PointGrid::new(&empty, 0.03);
        out.clear();
        grid.ball(&empty, &same[0], 0.03, 0.0009, 3, &mut out);
        assert!(out.is_empty());
    }
}
