//! A spatial hash grid that finds every pair of points closer than a cutoff in time linear in
//! their number (for points not crowded into a few cells).

/// The neighbouring cells visited from a point's cell: one of each opposite pair, so that the
/// points of two neighbouring cells are compared once.
const HALF_NEIGHBOURS: [(i64, i64); 4] = [(1, -1), (1, 0), (1, 1), (0, 1)];

/// The grid's buffers, kept from one search to the next (a search allocates nothing).
#[derive(Debug, Clone)]
pub(super) struct PairGrid {
    /// Bucket mask (`buckets - 1`, a power of two).
    mask: u64,
    /// Each point's cell.
    cell: Vec<(i64, i64)>,
    /// Start of each bucket in `order` (`buckets + 1` entries).
    start: Vec<u32>,
    /// Point indices sorted by bucket.
    order: Vec<u32>,
    /// Each point's bucket.
    bucket: Vec<u32>,
}

/// `|p - q|` [px], written once so that every path measures a pair to the same bits.
#[inline]
pub(super) fn distance(p: (f64, f64), q: (f64, f64)) -> f64 {
    let (dx, dy) = (p.0 - q.0, p.1 - q.1);
    (dx * dx + dy * dy).sqrt()
}

/// A cell's bucket.
#[inline]
fn hash(c: (i64, i64), mask: u64) -> usize {
    let h = (c.0 as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (c.1 as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    ((h ^ (h >> 29)) & mask) as usize
}

impl PairGrid {
    /// A grid for `n` points.
    pub(super) fn new(n: usize) -> Self {
        let buckets = (2 * n).next_power_of_two().max(2);
        Self {
            mask: buckets as u64 - 1,
            cell: vec![(0, 0); n],
            start: vec![0; buckets + 1],
            order: vec![0; n],
            bucket: vec![0; n],
        }
    }

    /// Calls `found(i, j, d)` for every pair `i != j` of finite points of `p` whose distance
    /// `d = |p_i - p_j|` is below `cutoff` [px], once per pair (in no fixed order of `i`, `j`).
    pub(super) fn each_pair(
        &mut self,
        p: &[(f64, f64)],
        cutoff: f64,
        mut found: impl FnMut(usize, usize, f64),
    ) {
        self.fill(p, cutoff);
        for (i, &(x, y)) in p.iter().enumerate() {
            if !(x.is_finite() && y.is_finite()) {
                continue;
            }
            let (cx, cy) = self.cell[i];
            self.visit(p, i, (cx, cy), true, cutoff, &mut found);
            for (dx, dy) in HALF_NEIGHBOURS {
                self.visit(p, i, (cx + dx, cy + dy), false, cutoff, &mut found);
            }
        }
    }

    /// Sorts the points into buckets of cells `w` wide (a counting sort).
    fn fill(&mut self, p: &[(f64, f64)], w: f64) {
        self.start.fill(0);
        for (i, &(x, y)) in p.iter().enumerate() {
            // Saturating casts: a far or non-finite point lands in a corner cell.
            let c = ((x / w).floor() as i64, (y / w).floor() as i64);
            let b = hash(c, self.mask);
            self.cell[i] = c;
            self.bucket[i] = b as u32;
            self.start[b + 1] += 1;
        }
        for b in 1..self.start.len() {
            self.start[b] += self.start[b - 1];
        }
        for i in 0..p.len() {
            let b = self.bucket[i] as usize;
            self.order[self.start[b] as usize] = i as u32;
            self.start[b] += 1;
        }
        // `start[b]` now ends bucket b: shift back by one bucket.
        for b in (1..self.start.len()).rev() {
            self.start[b] = self.start[b - 1];
        }
        self.start[0] = 0;
    }

    /// Compares point `i` with every point of cell `c` (only the higher indices when `c` is its
    /// own cell).
    #[inline]
    fn visit(
        &self,
        p: &[(f64, f64)],
        i: usize,
        c: (i64, i64),
        own: bool,
        cutoff: f64,
        found: &mut impl FnMut(usize, usize, f64),
    ) {
        let b = hash(c, self.mask);
        for k in self.start[b]..self.start[b + 1] {
            let j = self.order[k as usize] as usize;
            if (own && j <= i) || self.cell[j] != c {
                continue;
            }
            let d = distance(p[i], p[j]);
            if d < cutoff {
                found(i, j, d);
            }
        }
    }
}
