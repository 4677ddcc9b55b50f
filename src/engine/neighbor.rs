//! Neighbour search: a cell list (periodic in x, spanning only the height the particles occupy)
//! feeds a Verlet table with a skin; the table carries the contact table — the shear displacement
//! δs of each pair actually in contact — which survives rebuilds.
//!
//! The Verlet table is a half list in compressed rows (`start`, `nbr`, row i holds j > i, sorted)
//! so the force loop streams through one flat array. `shear[k]` belongs to pair `k`: between
//! rebuilds the contact table lives in the same order as the Verlet table (an O(1) lookup in the
//! force loop); at a rebuild each new row takes its δs from the same row of the old table (both
//! sorted by partner). After a renumbering the contact table is taken out as a sorted list of
//! `(i, j, δs)` — the paper's second table — renumbered and merged into the new rows.

use super::simd::compiled_for;

/// One contact of the contact table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// First particle (i < j).
    pub i: u32,
    /// Second particle.
    pub j: u32,
    /// Accumulated shear displacement δs, cm.
    pub shear: f64,
}

/// Verlet table with skin, plate candidate lists and the contact history.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Neighbors {
    /// Skin thickness, cm.
    pub skin: f64,
    /// Row starts: pairs of i are `nbr[start[i]..start[i+1]]` ([`Neighbors::start`]). Only the
    /// engine writes them (its builds, or a restore that checks them): the pair loops index by
    /// the table unchecked.
    pub(super) start: Vec<u32>,
    /// Partner indices j > i ([`Neighbors::nbr`]).
    pub(super) nbr: Vec<u32>,
    /// δs of each listed pair (0 when not in contact), cm.
    pub shear: Vec<f64>,
    /// Positions at the last build, cm (the displacement test's reference).
    pub x_ref: Vec<f64>,
    /// See `x_ref`.
    pub y_ref: Vec<f64>,
    /// Particles that may touch the bottom plate before the next rebuild.
    pub bottom: Vec<u32>,
    /// Particles that may touch the top plate before the next rebuild (usually none).
    pub top: Vec<u32>,
    /// δs of each particle against the bottom plate, cm.
    pub bottom_shear: Vec<f64>,
    /// δs of each particle against the top plate, cm.
    pub top_shear: Vec<f64>,
    /// Particles that may touch the sidewall at x = 0 before the next rebuild (empty without
    /// sidewalls).
    pub left: Vec<u32>,
    /// Particles that may touch the sidewall at x = W before the next rebuild.
    pub right: Vec<u32>,
    /// δs of each particle against the wall at x = 0, cm (empty without sidewalls).
    pub left_shear: Vec<f64>,
    /// δs of each particle against the wall at x = W, cm (empty without sidewalls).
    pub right_shear: Vec<f64>,
    /// Number of builds so far.
    pub builds: u64,
}

/// Geometry the search needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Domain {
    /// Periodic width W, cm.
    pub width: f64,
    /// Lowest and highest bottom-plate position, cm.
    pub bottom_range: (f64, f64),
    /// Lowest top-plate position, cm.
    pub top_lowest: f64,
    /// Walls at x = 0 and x = W: x is not periodic (no pair across the walls, wall candidates
    /// listed).
    pub sidewalls: bool,
}

/// A permutation that orders particles by cell — columns of cells left to right, each bottom to
/// top — so that particles that interact sit close in memory (a partner is at most about two
/// columns of cells away in the order), and consecutive index ranges are vertical strips of the
/// bed, alike in contacts, which the parallel pair loop splits between threads. `reach` is the
/// cell size, cm.
pub fn spatial_order(x: &[f64], y: &[f64], width: f64, reach: f64) -> Vec<u32> {
    let y_min = y.iter().cloned().fold(f64::INFINITY, f64::min);
    let nx = ((width / reach).floor() as u64).max(1);
    let key = |i: usize| {
        let cx = ((x[i] / width * nx as f64) as u64).min(nx - 1);
        let cy = ((y[i] - y_min) / reach) as u64;
        (cx, cy)
    };
    let keys: Vec<(u64, u64)> = (0..x.len()).map(key).collect();
    let ny = keys
        .iter()
        .map(|k| k.1)
        .max()
        .map_or(1, |m| m.saturating_add(1));
    let n = x.len() as u64;
    if nx.saturating_mul(ny) > 8 * n.max(1) {
        // (A few particles far above the bed would make the cell count explode: sort instead.)
        let mut order: Vec<u32> = (0..n as u32).collect();
        order.sort_unstable_by_key(|&i| (keys[i as usize], i));
        return order;
    }
    // A counting sort by cell (column-major), stable in the particle number: the order by
    // (column, row, number) in O(N) — the comparison sort took ≈ 2 ms at N = 10⁴ in a falling
    // bed, where each renumbering reorders much.
    let cell: Vec<usize> = keys
        .iter()
        .map(|&(cx, cy)| (cx * ny + cy) as usize)
        .collect();
    by_cell(&cell, (nx * ny) as usize).1
}

/// The particles 0..n grouped by cell (`cells[i]` < `ncell`), in increasing number within a
/// cell (a counting sort): where each cell's run starts in the order (`ncell` + 1 entries, the
/// last = n) and the order itself.
fn by_cell(cells: &[usize], ncell: usize) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32; ncell + 1];
    for &c in cells {
        start[c + 1] += 1;
    }
    for c in 0..ncell {
        start[c + 1] += start[c];
    }
    let mut fill = start.clone();
    let mut order = vec![0u32; cells.len()];
    for (i, &c) in cells.iter().enumerate() {
        order[fill[c] as usize] = i as u32;
        fill[c] += 1;
    }
    (start, order)
}

/// The rows 0..n cut into one consecutive piece per rayon thread when `parallel` (and there are
/// at least two rows per thread), else one piece: how the build shares its row loops.
pub fn row_pieces(n: usize, parallel: bool) -> Vec<std::ops::Range<usize>> {
    let threads = rayon::current_num_threads();
    if !parallel || threads < 2 || n < 2 * threads {
        return std::iter::once(0..n).collect();
    }
    let per = n.div_ceil(threads);
    (0..threads)
        .map(|t| t * per..((t + 1) * per).min(n))
        .collect()
}

/// Run `f(rows, out)` over the rows 0..n in the pieces of [`row_pieces`], each with `out` the
/// piece's share of the per-pair array `v` (`start` the table's row starts, `out[0]` the piece's
/// first pair); on all rayon threads when `parallel`.
pub fn each_row_piece<T: Send>(
    v: &mut [T],
    start: &[u32],
    parallel: bool,
    f: impl Fn(std::ops::Range<usize>, &mut [T]) + Sync,
) {
    use rayon::prelude::*;
    let pieces = row_pieces(start.len().saturating_sub(1), parallel);
    if pieces.len() == 1 {
        return f(pieces[0].clone(), v);
    }
    let mut rest = v;
    let mut parts = Vec::with_capacity(pieces.len());
    for r in &pieces {
        let len = (start[r.end] - start[r.start]) as usize;
        let (part, tail) = std::mem::take(&mut rest).split_at_mut(len);
        parts.push(part);
        rest = tail;
    }
    pieces
        .into_par_iter()
        .zip(parts)
        .for_each(|(r, out)| f(r, out));
}

/// Minimum-image separation in x for coordinates in [0, W).
#[inline(always)]
pub fn min_image(dx: f64, width: f64) -> f64 {
    if dx > 0.5 * width {
        dx - width
    } else if dx < -0.5 * width {
        dx + width
    } else {
        dx
    }
}

/// Squared displacement of particle `i` from its reference position, cm², with |min_image(dx)|
/// as min(|dx|, W − |dx|): no branch, so the loops below vectorise (x may lie just outside
/// [0, W) after the predictor; squared, the sign does not matter).
#[inline(always)]
fn shift2(x: f64, y: f64, x0: f64, y0: f64, width: f64) -> f64 {
    let adx = (x - x0).abs();
    let other = width - adx;
    let dx = if other < adx { other } else { adx };
    let dy = y - y0;
    dx * dx + dy * dy
}

/// The largest squared displacement from the reference positions, cm² (0 for no particles). A
/// maximum by selects in four lanes, so it vectorises; a NaN compares false and is skipped (the
/// health check catches it).
#[inline(always)]
fn largest_shift2(x: &[f64], y: &[f64], x0: &[f64], y0: &[f64], width: f64) -> f64 {
    let n = x.len();
    let (y, x0, y0) = (&y[..n], &x0[..n], &y0[..n]);
    let mut acc = [0.0f64; 4];
    // In chunks of four, zipped, so that no index is checked and the lanes become one vector.
    let (xc, yc, x0c, y0c) = (
        x.chunks_exact(4),
        y.chunks_exact(4),
        x0.chunks_exact(4),
        y0.chunks_exact(4),
    );
    let whole = n - xc.remainder().len();
    for (((x, y), x0), y0) in xc.zip(yc).zip(x0c).zip(y0c) {
        for l in 0..4 {
            let s = shift2(x[l], y[l], x0[l], y0[l], width);
            acc[l] = if s > acc[l] { s } else { acc[l] };
        }
    }
    for i in whole..n {
        let s = shift2(x[i], y[i], x0[i], y0[i], width);
        acc[0] = if s > acc[0] { s } else { acc[0] };
    }
    acc.into_iter().fold(0.0, |m, s| if s > m { s } else { m })
}

/// How many particles moved farther than √`limit` (cm) from their reference positions.
#[inline(always)]
fn count_beyond(x: &[f64], y: &[f64], x0: &[f64], y0: &[f64], width: f64, limit: f64) -> u64 {
    let n = x.len();
    let (y, x0, y0) = (&y[..n], &x0[..n], &y0[..n]);
    let mut count = 0u64;
    for i in 0..n {
        count += (shift2(x[i], y[i], x0[i], y0[i], width) > limit) as u64;
    }
    count
}

compiled_for! {
    /// [`largest_shift2`] on the widest vectors the CPU has.
    fn largest(x: &[f64], y: &[f64], x0: &[f64], y0: &[f64], width: f64) -> f64 = largest_shift2;
    // The same loops compiled for AVX2, chosen at run time (comparisons only: the same answers).
    unsafe fn largest_avx2 for "avx2"
}

compiled_for! {
    /// [`count_beyond`] on the widest vectors the CPU has.
    fn count(x: &[f64], y: &[f64], x0: &[f64], y0: &[f64], width: f64, limit: f64) -> u64
        = count_beyond;
    unsafe fn count_avx2 for "avx2"
}

impl Neighbors {
    /// Row starts of the Verlet table: the pairs of i are `nbr()[start()[i]..start()[i + 1]]`.
    pub fn start(&self) -> &[u32] {
        &self.start
    }

    /// Second partners j > i of the listed pairs, row by row (sorted within a row).
    pub fn nbr(&self) -> &[u32] {
        &self.nbr
    }

    /// An empty table for `n` particles with the given skin (cm); call [`Neighbors::build`] next.
    pub fn new(n: usize, skin: f64) -> Neighbors {
        Neighbors {
            skin,
            start: vec![0; n + 1],
            bottom_shear: vec![0.0; n],
            top_shear: vec![0.0; n],
            ..Default::default()
        }
    }

    /// The table a checkpoint stored ([`crate::engine::access::Saved`]), taken as it is: the
    /// caller ([`crate::engine::step::Simulation::restore`]) has checked its form.
    pub(super) fn restored(t: super::access::SavedTable) -> Neighbors {
        let super::access::SavedTable {
            skin,
            start,
            nbr,
            shear,
            x_ref,
            y_ref,
            bottom,
            top,
            bottom_shear,
            top_shear,
            left,
            right,
            left_shear,
            right_shear,
            builds,
        } = t;
        Neighbors {
            skin,
            start,
            nbr,
            shear,
            x_ref,
            y_ref,
            bottom,
            top,
            bottom_shear,
            top_shear,
            left,
            right,
            left_shear,
            right_shear,
            builds,
        }
    }

    /// True when two particles may have closed the skin since the last build: when the two
    /// largest displacements d₁ ≥ d₂ add up to more than the skin. A pair not listed was at
    /// least a_i + a_j + skin apart and has closed by at most d_i + d_j ≤ d₁ + d₂, so no contact
    /// is missed; the usual test (d₁ > skin/2) rebuilds earlier whenever one particle outruns
    /// the rest, as the fastest grain of a vibrated bed does (BENCHMARKS.md, row "Verlet table
    /// with a skin").
    pub fn needs_rebuild(&self, x: &[f64], y: &[f64], width: f64) -> bool {
        let n = x.len();
        if self.x_ref.len() != n {
            return true;
        }
        self.rebuild_due(largest(x, y, &self.x_ref, &self.y_ref, width), x, y, width)
    }

    /// The largest squared displacement (cm²) in the block of particles starting at `first`
    /// (positions `x`, `y`) since the last build; infinite when the last build did not cover the
    /// block. The maximum over all blocks goes to [`Neighbors::rebuild_due`].
    pub fn block_shift2(&self, first: usize, x: &[f64], y: &[f64], width: f64) -> f64 {
        let end = first + x.len();
        if self.x_ref.len() < end || y.len() != x.len() {
            return f64::INFINITY;
        }
        largest(
            x,
            y,
            &self.x_ref[first..end],
            &self.y_ref[first..end],
            width,
        )
    }

    /// [`Neighbors::needs_rebuild`] given the largest squared displacement `d1_2` (cm²) of all
    /// particles. Only when d₁ > skin/2 does it look for a second particle beyond skin − d₁ (a
    /// second pass; d₁ itself is one).
    pub fn rebuild_due(&self, d1_2: f64, x: &[f64], y: &[f64], width: f64) -> bool {
        let half = 0.5 * self.skin;
        if d1_2 <= half * half {
            return false;
        }
        let d1 = d1_2.sqrt();
        let n = x.len();
        if d1 >= self.skin || self.x_ref.len() != n || y.len() != n {
            return true;
        }
        let rest = self.skin - d1;
        count(x, y, &self.x_ref, &self.y_ref, width, rest * rest) >= 2
    }

    /// The contact table: every listed pair with a δs other than +0 (a pair apart; −0 is a
    /// touching contact without history, `CundallStrack::force_step`), sorted by (i, j).
    pub fn contacts(&self) -> Vec<Contact> {
        let mut out = Vec::new();
        for i in 0..self.start.len().saturating_sub(1) {
            for k in self.start[i] as usize..self.start[i + 1] as usize {
                if self.shear[k].to_bits() != 0 {
                    out.push(Contact {
                        i: i as u32,
                        j: self.nbr[k],
                        shear: self.shear[k],
                    });
                }
            }
        }
        out
    }

    /// Rebuild the Verlet table and the plate candidate lists from positions `x` (in [0, W)), `y`
    /// and radii `a`, carrying every contact's δs over (the particles keep their numbers).
    pub fn build(&mut self, x: &[f64], y: &[f64], a: &[f64], dom: &Domain) {
        self.rebuild(x, y, a, dom, false);
    }

    /// [`Neighbors::build`], with `parallel` the rows searched and their δs carried over on all
    /// rayon threads (the same table). Each new row takes its δs from the same row of the old
    /// table (both sorted by partner): no contact list in between.
    pub fn rebuild(&mut self, x: &[f64], y: &[f64], a: &[f64], dom: &Domain, parallel: bool) {
        let n = x.len();
        let old_start = std::mem::take(&mut self.start);
        let old_nbr = std::mem::take(&mut self.nbr);
        let old_shear = std::mem::take(&mut self.shear);
        self.search(x, y, a, dom, parallel);
        self.shear.resize(self.nbr.len(), 0.0);
        // (Without an old table for these particles every δs starts at zero.)
        if old_start.len() == n + 1 && old_start[n] as usize == old_nbr.len() {
            let (start, nbr) = (&self.start[..], &self.nbr[..]);
            let carry = |rows: std::ops::Range<usize>, out: &mut [f64]| {
                let base = start[rows.start] as usize;
                for i in rows {
                    let (mut o, end) = (old_start[i] as usize, old_start[i + 1] as usize);
                    for k in start[i] as usize..start[i + 1] as usize {
                        let j = nbr[k];
                        while o < end && old_nbr[o] < j {
                            o += 1; // the pair left the skin: it cannot still be in contact
                        }
                        // (+0 is no contact, as in the contact table; −0 is a touching contact
                        // without history, which the onset correction tells from a pair apart.)
                        out[k - base] = if o < end && old_nbr[o] == j && old_shear[o].to_bits() != 0
                        {
                            old_shear[o]
                        } else {
                            0.0
                        };
                    }
                }
            };
            each_row_piece(&mut self.shear, start, parallel, carry);
        }
        self.finish(x, y, a, dom);
    }

    /// Rebuild as [`Neighbors::build`], taking the contact table from `history` (sorted by
    /// (i, j), i < j) instead of the current rows: used after the particles were renumbered.
    /// With `parallel` the rows are searched on all rayon threads (the same table).
    pub fn build_with(
        &mut self,
        x: &[f64],
        y: &[f64],
        a: &[f64],
        dom: &Domain,
        history: &[Contact],
        parallel: bool,
    ) {
        let n = x.len();
        self.search(x, y, a, dom, parallel);
        // Merge the old contact table into the new rows (both sorted by (i, j)).
        self.shear.clear();
        self.shear.resize(self.nbr.len(), 0.0);
        let mut h = history.iter().peekable();
        for i in 0..n {
            for k in self.start[i] as usize..self.start[i + 1] as usize {
                let j = self.nbr[k];
                while let Some(c) = h.peek() {
                    if (c.i as usize, c.j) < (i, j) {
                        h.next(); // the pair left the skin: it cannot still be in contact
                    } else {
                        break;
                    }
                }
                if let Some(c) = h.peek() {
                    if c.i as usize == i && c.j == j {
                        self.shear[k] = c.shear;
                        h.next();
                    }
                }
            }
        }
        self.finish(x, y, a, dom);
    }

    /// The Verlet rows (`start`, `nbr`) from a cell list; with `parallel` on all rayon threads.
    fn search(&mut self, x: &[f64], y: &[f64], a: &[f64], dom: &Domain, parallel: bool) {
        let n = x.len();
        assert!(
            y.len() == n && a.len() == n,
            "positions and radii of unequal lengths"
        );
        let a_max = a.iter().cloned().fold(0.0, f64::max);
        let reach = 2.0 * a_max + self.skin;

        // Cell list over x ∈ [0, W) and y ∈ [y_min, y_max] of the particles only.
        let y_min = y.iter().cloned().fold(f64::INFINITY, f64::min);
        let y_max = y.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let mut nx = (dom.width / reach).floor().max(1.0) as usize;
        if nx < 3 {
            nx = 1; // fewer than 3 columns would visit a column twice: search all of x instead
        }
        let ny = (((y_max - y_min) / reach).floor() as usize + 1).max(1);
        let cw = dom.width / nx as f64;
        // Cells numbered column by column (x-major): the three cells of a column that a
        // particle's search visits are then one contiguous run of `sorted`.
        let cell_of = |i: usize| -> usize {
            let cx = ((x[i] / cw) as usize).min(nx - 1);
            let cy = (((y[i] - y_min) / reach) as usize).min(ny - 1);
            cx * ny + cy
        };
        let ncell = nx * ny;
        let cells: Vec<usize> = if parallel && rayon::current_num_threads() > 1 {
            use rayon::prelude::*;
            (0..n).into_par_iter().map(cell_of).collect()
        } else {
            (0..n).map(cell_of).collect()
        };
        let (count, sorted) = by_cell(&cells, ncell);

        // Between sidewalls no pair reaches across the box: an infinite period makes the minimum
        // image the plain difference, so the far column's candidates fail the cut.
        let width = if dom.sidewalls {
            f64::INFINITY
        } else {
            dom.width
        };
        let skin = self.skin;
        // Rows `rows` of the table: partners appended to `nbr`, each row's end to `ends`.
        let search = |rows: std::ops::Range<usize>, nbr: &mut Vec<u32>, ends: &mut Vec<u32>| {
            let mut row: Vec<u32> = Vec::with_capacity(32);
            for i in rows {
                row.clear();
                let c = cells[i];
                let (cx, cy) = (c / ny, c % ny);
                let (xi, yi, ai) = (x[i], y[i], a[i]);
                // The columns left, here and right (periodic), without a division per cell; with
                // a single column only that one (the x search then covers the whole width).
                let left = if cx == 0 { nx - 1 } else { cx - 1 };
                let right = if cx + 1 == nx { 0 } else { cx + 1 };
                let cols = [cx, left, right];
                let cols = &cols[..if nx == 1 { 1 } else { 3 }];
                let (ylo, yhi) = (cy.saturating_sub(1), (cy + 1).min(ny - 1));
                for &xx in cols {
                    // Rows ylo..=yhi of column xx: 3 × 3 cells in three runs instead of nine
                    // (measured: the build 1.13× faster at N = 100, 1.23× at 1,000, 1.35× at
                    // 10⁴). Every candidate is tested, j > i among them, without a branch.
                    let (base, hi) = (xx * ny, count[xx * ny + yhi + 1] as usize);
                    let mut lo = count[base + ylo] as usize;
                    // A cell lists its members in increasing index (the counting sort visits
                    // them in order), so one whose last member is ≤ i holds no partner: the
                    // run starts after such leading cells. In the spatial numbering these are
                    // the whole column on the left and the cell below.
                    for cell in base + ylo..=base + yhi {
                        let end = count[cell + 1] as usize;
                        if end > lo && sorted[end - 1] as usize > i {
                            break;
                        }
                        lo = end;
                    }
                    let members = &sorted[lo..hi];
                    // Candidates are written into spare capacity (no zeroing call per run):
                    // every slot below the final `len` was written before `len` passed it.
                    row.reserve(members.len());
                    let (mut len, slots) = (row.len(), row.as_mut_ptr());
                    for &j in members {
                        let j = j as usize;
                        // SAFETY: `sorted` is a permutation of 0..n (the counting sort above)
                        // and x, y, a have length n (asserted on entry); len counts at most
                        // the candidates `row` was just reserved for.
                        let (xj, yj, aj) = unsafe {
                            slots.add(len).write(j as u32);
                            (
                                *x.get_unchecked(j),
                                *y.get_unchecked(j),
                                *a.get_unchecked(j),
                            )
                        };
                        let dx = min_image(xi - xj, width);
                        let dy = yi - yj;
                        let cut = ai + aj + skin;
                        len += ((j > i) & (dx * dx + dy * dy < cut * cut)) as usize;
                    }
                    // SAFETY: slots 0..len are initialised (above) and within the capacity.
                    unsafe { row.set_len(len) };
                }
                row.sort_unstable();
                nbr.extend_from_slice(&row);
                ends.push(nbr.len() as u32);
            }
        };
        self.start.clear();
        self.nbr.clear();
        self.start.push(0);
        let pieces = row_pieces(n, parallel);
        if pieces.len() > 1 {
            use rayon::prelude::*;
            // One piece of rows per thread, joined in order: the same rows as the serial search.
            let parts: Vec<(Vec<u32>, Vec<u32>)> = pieces
                .into_par_iter()
                .map(|r| {
                    let (mut nbr, mut ends) = (Vec::new(), Vec::with_capacity(r.len()));
                    search(r, &mut nbr, &mut ends);
                    (nbr, ends)
                })
                .collect();
            for (nbr, ends) in parts {
                let base = self.nbr.len() as u32;
                self.start.extend(ends.iter().map(|e| e + base));
                self.nbr.extend_from_slice(&nbr);
            }
        } else {
            search(0..n, &mut self.nbr, &mut self.start);
        }
    }

    /// After the search: the plate candidate lists, the reference positions, the count.
    fn finish(&mut self, x: &[f64], y: &[f64], a: &[f64], dom: &Domain) {
        let (n, skin) = (x.len(), self.skin);
        // Plate candidates: within reach of the plate's extreme position before the next rebuild
        // (one particle alone may move by almost the whole skin before the next build).
        let margin = skin;
        self.bottom.clear();
        self.top.clear();
        for i in 0..n {
            if y[i] - a[i] - margin < dom.bottom_range.1 {
                self.bottom.push(i as u32);
            } else {
                self.bottom_shear[i] = 0.0;
            }
            if y[i] + a[i] + margin > dom.top_lowest {
                self.top.push(i as u32);
            } else {
                self.top_shear[i] = 0.0;
            }
        }
        self.left.clear();
        self.right.clear();
        if dom.sidewalls {
            self.left_shear.resize(n, 0.0);
            self.right_shear.resize(n, 0.0);
            for i in 0..n {
                if x[i] - a[i] - margin < 0.0 {
                    self.left.push(i as u32);
                } else {
                    self.left_shear[i] = 0.0;
                }
                if x[i] + a[i] + margin > dom.width {
                    self.right.push(i as u32);
                } else {
                    self.right_shear[i] = 0.0;
                }
            }
        } else {
            self.left_shear.clear();
            self.right_shear.clear();
        }

        self.x_ref.clear();
        self.x_ref.extend_from_slice(x);
        self.y_ref.clear();
        self.y_ref.extend_from_slice(y);
        self.builds += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::rng::Rng;

    /// Truth: the spatial order is the order by (column of cells, row of cells, particle
    /// number) by definition; a plain sort of those keys, written out here, must agree — for a
    /// bed and for one with a particle far above it (the path without a cell count).
    #[test]
    fn spatial_order_is_by_column_row_and_number() {
        let mut rng = Rng::new(7);
        let (n, width, reach) = (3000, 10.0, 0.34);
        let mut x: Vec<f64> = (0..n).map(|_| rng.uniform() * width).collect();
        let mut y: Vec<f64> = (0..n).map(|_| 0.1 + rng.uniform() * 2.0).collect();
        x[5] = width - 1e-12; // the last column's edge
        for tall in [false, true] {
            if tall {
                y[17] = 1.0e4;
            }
            let y_min = y.iter().cloned().fold(f64::INFINITY, f64::min);
            let nx = (width / reach).floor();
            let key = |i: usize| {
                let cx = ((x[i] / width * nx) as u64).min(nx as u64 - 1);
                ((cx, ((y[i] - y_min) / reach) as u64), i)
            };
            let mut want: Vec<usize> = (0..n).collect();
            want.sort_by_key(|&i| key(i));
            let got: Vec<usize> = spatial_order(&x, &y, width, reach)
                .into_iter()
                .map(|i| i as usize)
                .collect();
            assert_eq!(got, want, "tall = {tall}");
        }
    }

    /// The Verlet table holds exactly the pairs a brute-force search finds.
    #[test]
    fn matches_brute_force() {
        let mut r = Rng::new(3);
        let n = 400;
        let width = 4.0;
        let x: Vec<f64> = (0..n).map(|_| r.uniform() * width).collect();
        let y: Vec<f64> = (0..n).map(|_| r.uniform() * 6.0).collect();
        let a: Vec<f64> = (0..n).map(|_| 0.05 + 0.1 * r.uniform()).collect();
        let dom = Domain {
            width,
            bottom_range: (0.0, 0.0),
            top_lowest: 100.0,
            sidewalls: false,
        };
        let mut nb = Neighbors::new(n, 0.02);
        nb.build(&x, &y, &a, &dom);
        let mut brute = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let dx = min_image(x[i] - x[j], width);
                let dy = y[i] - y[j];
                let c = a[i] + a[j] + 0.02;
                if dx * dx + dy * dy < c * c {
                    brute.push((i as u32, j));
                }
            }
        }
        let mut listed = Vec::new();
        for i in 0..n {
            for k in nb.start[i] as usize..nb.start[i + 1] as usize {
                listed.push((i as u32, nb.nbr[k] as usize));
            }
        }
        assert_eq!(listed, brute);
        assert!(!listed.is_empty());
    }

    /// A rebuild carries every δs from the old rows, serial or on two threads, exactly as the
    /// merge of the contact table does (the path taken after a renumbering), the sign of a zero
    /// included.
    #[test]
    fn rebuild_carries_shear_as_the_contact_table() {
        let mut r = Rng::new(5);
        let (n, width) = (3000, 12.0);
        let dom = Domain {
            width,
            bottom_range: (0.0, 0.05),
            top_lowest: 100.0,
            sidewalls: false,
        };
        let x: Vec<f64> = (0..n).map(|_| r.uniform() * width).collect();
        let y: Vec<f64> = (0..n).map(|_| r.uniform() * 3.0).collect();
        let a: Vec<f64> = (0..n).map(|_| 0.05 + 0.05 * r.uniform()).collect();
        let mut nb = Neighbors::new(n, 0.04);
        nb.build(&x, &y, &a, &dom);
        for s in nb.shear.iter_mut() {
            let u = r.uniform();
            *s = if u < 0.4 {
                u - 0.2
            } else if u < 0.45 {
                -0.0
            } else {
                0.0
            };
        }
        let x2: Vec<f64> = x
            .iter()
            .map(|&v| (v + 0.05 * (r.uniform() - 0.5)).rem_euclid(width))
            .collect();
        let y2: Vec<f64> = y.iter().map(|&v| v + 0.05 * (r.uniform() - 0.5)).collect();
        let mut merged = nb.clone();
        merged.build_with(&x2, &y2, &a, &dom, &nb.contacts(), false);
        let mut serial = nb.clone();
        serial.rebuild(&x2, &y2, &a, &dom, false);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let mut two = nb.clone();
        pool.install(|| two.rebuild(&x2, &y2, &a, &dom, true));
        let carried = serial.shear.iter().filter(|s| **s != 0.0).count();
        assert!(carried > 500, "too few contacts carried: {carried}");
        assert!(serial.nbr != nb.nbr, "the moves should change the table");
        // −0 is a touching contact without history (the onset correction's mark), +0 a pair
        // apart: both signs survive as they were.
        let negative = |v: &[f64]| {
            v.iter()
                .filter(|s| s.to_bits() == (-0.0f64).to_bits())
                .count()
        };
        assert!(
            negative(&serial.shear) > 50,
            "−0 histories were not carried"
        );
        let marked = nb.shear.iter().filter(|s| s.to_bits() != 0).count();
        assert!(marked > negative(&nb.shear) + 500);
        assert_eq!(nb.contacts().len(), marked, "the contact table drops −0");
        assert_eq!(serial, merged);
        assert_eq!(two, merged);
    }

    /// The rebuild test: one particle may run almost the whole skin alone; two particles that
    /// together run more than the skin force a rebuild; and whenever it says "no rebuild", every
    /// pair in contact is in the table (random moves of random beds).
    #[test]
    fn rebuild_when_two_displacements_close_the_skin() {
        let mut r = Rng::new(11);
        let (n, width, skin) = (300, 3.0, 0.04);
        let dom = Domain {
            width,
            bottom_range: (0.0, 0.0),
            top_lowest: 100.0,
            sidewalls: false,
        };
        let mut closer = 0;
        for trial in 0..200 {
            let x: Vec<f64> = (0..n).map(|_| r.uniform() * width).collect();
            let y: Vec<f64> = (0..n).map(|_| r.uniform() * 4.0).collect();
            let a: Vec<f64> = (0..n).map(|_| 0.05 + 0.05 * r.uniform()).collect();
            let mut nb = Neighbors::new(n, skin);
            nb.build(&x, &y, &a, &dom);
            assert!(!nb.needs_rebuild(&x, &y, width));
            // One particle alone, 0.9 skin: no rebuild; a second one at 0.2 skin: rebuild.
            let (mut x1, mut y1) = (x.clone(), y.clone());
            x1[7] = (x1[7] + 0.9 * skin).rem_euclid(width);
            assert!(!nb.needs_rebuild(&x1, &y1, width), "trial {trial}");
            y1[100] -= 0.2 * skin;
            assert!(nb.needs_rebuild(&x1, &y1, width), "trial {trial}");
            // Random moves of up to 0.3 skin each and of 0.65 skin for one particle: together
            // less than the skin, so no rebuild, and no contact may be missing from the table.
            let (mut x2, mut y2) = (x.clone(), y.clone());
            for i in 0..n {
                let far = if i == trial % n {
                    0.65
                } else {
                    0.3 * r.uniform()
                };
                let t = r.uniform() * std::f64::consts::TAU;
                x2[i] = (x2[i] + far * skin * t.cos()).rem_euclid(width);
                y2[i] += far * skin * t.sin();
            }
            assert!(!nb.needs_rebuild(&x2, &y2, width), "trial {trial}");
            for i in 0..n {
                for j in i + 1..n {
                    let dx = min_image(x2[i] - x2[j], width);
                    let dy = y2[i] - y2[j];
                    let d = (dx * dx + dy * dy).sqrt();
                    if d < a[i] + a[j] + 0.5 * skin {
                        closer += 1; // closer than the skin's half: the hard cases
                    }
                    if d < a[i] + a[j] {
                        let row = &nb.nbr[nb.start[i] as usize..nb.start[i + 1] as usize];
                        assert!(row.contains(&(j as u32)), "pair ({i}, {j}) missed");
                    }
                }
            }
        }
        assert!(closer > 1000, "too few close pairs to test: {closer}");
    }
}
