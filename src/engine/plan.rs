//! The plan: the order in which the pair loop visits a Verlet table (pairs touching at the
//! build first) and its split into blocks, with the pairs crossing a block boundary.

use super::neighbor::min_image;

/// The order in which the pair loop visits one Verlet table, and its split between tasks.
///
/// The pairs that touched at the build come first, then the rest (each part in table order):
/// whether a listed pair touches is a branch the CPU cannot learn for the ≈ 25,000 pairs of an
/// N = 10⁴ bed, taken in table order, but between two builds few pairs change side, so in this
/// order it is nearly always taken, then nearly always not (BENCHMARKS.md, row "Touching pairs
/// first").
/// The order is a function of the table and the build's positions only, so a run restored from
/// a checkpoint sums its forces as the uninterrupted run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Plan {
    /// The Verlet build this plan was made for.
    pub(super) builds: u64,
    /// Block c holds the rows (particles) `rows[c]..rows[c + 1]`.
    pub(super) rows: Vec<usize>,
    /// Crossing pairs (second partner in a later block than the first), block by block in the
    /// loop's order: their pair index and first partner.
    pub(super) ext_k: Vec<u32>,
    pub(super) ext_i: Vec<u32>,
    /// Block c's own crossing pairs are `ext_start[c]..ext_start[c + 1]`.
    pub(super) ext_start: Vec<usize>,
    /// The loop's visits, block by block: first partner, second partner and pair index; a
    /// crossing pair has `CROSSING` as its second partner and its place in `ext_k` as index.
    pub(super) ord_i: Vec<u32>,
    pub(super) ord_j: Vec<u32>,
    pub(super) ord_k: Vec<u32>,
    /// Block c's visits are `ord_start[c]..ord_start[c + 1]`, the pairs apart at the build from
    /// `ord_apart[c]` on.
    pub(super) ord_start: Vec<usize>,
    pub(super) ord_apart: Vec<usize>,
    /// Per block: the crossing pairs whose second partner it owns, in the loop's order (all
    /// touching ones of every block, then all apart ones), and where the apart ones begin.
    pub(super) incoming: Vec<Vec<u32>>,
    pub(super) incoming_apart: Vec<usize>,
}

/// Marks a crossing pair in `Plan::ord_j`.
pub(super) const CROSSING: u32 = u32::MAX;

/// Positions (cm) and radii (cm) for the plan's touch test at the build.
pub(super) struct Touching<'a> {
    pub(super) x: &'a [f64],
    pub(super) y: &'a [f64],
    pub(super) rad: &'a [f64],
    pub(super) width: f64,
}

impl Touching<'_> {
    /// Whether i and j overlapped at these positions (false if one has none: any order is
    /// correct, this one only the fastest).
    pub(super) fn pair(&self, i: usize, j: usize) -> bool {
        match (self.x.get(i), self.x.get(j), self.y.get(i), self.y.get(j)) {
            (Some(&xi), Some(&xj), Some(&yi), Some(&yj)) => {
                let (dx, dy) = (min_image(xi - xj, self.width), yi - yj);
                let sum = self.rad[i] + self.rad[j];
                dx * dx + dy * dy < sum * sum
            }
            _ => false,
        }
    }
}

impl Plan {
    /// The plan of a well-formed table (`start`, `nbr`) for `n` particles (the engine's own:
    /// `access`), in `blocks` blocks.
    pub(super) fn new(
        start: &[u32],
        nbr: &[u32],
        at_build: &Touching,
        n: usize,
        blocks: usize,
        builds: u64,
    ) -> Plan {
        // Equal numbers of pairs per block (the work), on row boundaries.
        let pairs = start[n] as usize;
        let mut rows = vec![0];
        for c in 1..blocks {
            let target = (pairs * c / blocks) as u32;
            let r = start[..=n].partition_point(|&s| s < target).min(n);
            rows.push(r.max(*rows.last().unwrap()));
        }
        rows.push(n);
        let mut plan = Plan {
            builds,
            incoming: vec![Vec::new(); blocks],
            ord_i: vec![0; pairs],
            ord_j: vec![0; pairs],
            ord_k: vec![0; pairs],
            ..Default::default()
        };
        // Each block fills its own stretch of the visits (one slot per pair of its rows).
        let mut stretches = Vec::with_capacity(blocks);
        let (mut oi, mut oj, mut ok) = (
            &mut plan.ord_i[..],
            &mut plan.ord_j[..],
            &mut plan.ord_k[..],
        );
        for c in 0..blocks {
            let len = (start[rows[c + 1]] - start[rows[c]]) as usize;
            let (a, rest_i) = std::mem::take(&mut oi).split_at_mut(len);
            let (b, rest_j) = std::mem::take(&mut oj).split_at_mut(len);
            let (d, rest_k) = std::mem::take(&mut ok).split_at_mut(len);
            (oi, oj, ok) = (rest_i, rest_j, rest_k);
            stretches.push((rows[c]..rows[c + 1], [a, b, d]));
        }
        let fill = |(rows, ord): (std::ops::Range<usize>, [&mut [u32]; 3])| {
            fill_block(start, nbr, at_build, rows, ord)
        };
        let parts: Vec<BlockOrder> = if blocks > 1 {
            use rayon::prelude::*;
            stretches.into_par_iter().map(fill).collect()
        } else {
            stretches.into_iter().map(fill).collect()
        };
        let (mut ord_at, mut ext_at) = (0, 0);
        let mut ext_apart = Vec::with_capacity(blocks);
        for (c, part) in parts.into_iter().enumerate() {
            plan.ord_start.push(ord_at);
            plan.ord_apart.push(ord_at + part.touching);
            plan.ext_start.push(ext_at);
            ext_apart.push(ext_at + part.ext_touching);
            ord_at += (start[rows[c + 1]] - start[rows[c]]) as usize;
            ext_at += part.ext_k.len();
            plan.ext_k.extend(part.ext_k);
            plan.ext_i.extend(part.ext_i);
        }
        plan.ord_start.push(ord_at);
        plan.ext_start.push(ext_at);
        // A block receives the touching crossing pairs of all earlier blocks, then the apart ones.
        for apart in [false, true] {
            if apart {
                plan.incoming_apart = plan.incoming.iter().map(Vec::len).collect();
            }
            for (c, &mid) in ext_apart.iter().enumerate() {
                let part = if apart {
                    mid..plan.ext_start[c + 1]
                } else {
                    plan.ext_start[c]..mid
                };
                for e in part {
                    let j = nbr[plan.ext_k[e] as usize] as usize;
                    let owner = rows.partition_point(|&r| r <= j) - 1;
                    plan.incoming[owner].push(e as u32);
                }
            }
        }
        plan.rows = rows;
        plan
    }

    /// Number of blocks.
    pub(super) fn len(&self) -> usize {
        self.rows.len().saturating_sub(1)
    }
}

/// One block's part of a [`Plan`], from [`fill_block`].
struct BlockOrder {
    /// Visits of pairs touching at the build (they come first).
    touching: usize,
    /// The block's crossing pairs in its order (pair index, first partner), and how many of
    /// them touched at the build (they come first).
    ext_k: Vec<u32>,
    ext_i: Vec<u32>,
    ext_touching: usize,
}

/// Fill block `rows`'s visits `ord` (first partner, second partner, pair index; one slot per
/// pair of its rows): touching pairs in table order from the front, the others from the back,
/// then turned round, so that no branch depends on the class (it would cost as much here as in
/// the force loop). A crossing pair's index is its place in the block's own crossing list.
fn fill_block(
    start: &[u32],
    nbr: &[u32],
    at_build: &Touching,
    rows: std::ops::Range<usize>,
    ord: [&mut [u32]; 3],
) -> BlockOrder {
    let [ord_i, ord_j, ord_k] = ord;
    let end = rows.end;
    let (mut front, mut back) = (0, ord_i.len());
    let mut ext = [(Vec::new(), Vec::new()), (Vec::new(), Vec::new())];
    for i in rows {
        let row = start[i] as usize..start[i + 1] as usize;
        for (k, &j) in row.clone().zip(&nbr[row]) {
            let touch = at_build.pair(i, j as usize);
            let q = if touch { front } else { back - 1 };
            ord_i[q] = i as u32;
            ord_j[q] = j;
            ord_k[q] = k as u32;
            // Rare (a block's edge), so a branch.
            if j as usize >= end {
                let (ks, is) = &mut ext[usize::from(!touch)];
                ord_j[q] = CROSSING;
                ord_k[q] = ks.len() as u32;
                ks.push(k as u32);
                is.push(i as u32);
            }
            front += usize::from(touch);
            back -= usize::from(!touch);
        }
    }
    debug_assert_eq!(front, back);
    ord_i[front..].reverse();
    ord_j[front..].reverse();
    ord_k[front..].reverse();
    let [(mut ext_k, mut ext_i), (apart_k, apart_i)] = ext;
    let ext_touching = ext_k.len();
    for (j, k) in ord_j[front..].iter().zip(&mut ord_k[front..]) {
        if *j == CROSSING {
            *k += ext_touching as u32;
        }
    }
    ext_k.extend(apart_k);
    ext_i.extend(apart_i);
    BlockOrder {
        touching: front,
        ext_k,
        ext_i,
        ext_touching,
    }
}

#[cfg(test)]
mod tests {
    use super::{Plan, Touching, CROSSING};
    use crate::engine::health::well_formed_table;
    use crate::model::rng::Rng;

    /// The plan visits every pair of the table exactly once, each block its own rows' pairs,
    /// those touching at the build before the others and each part in table order; a crossing
    /// pair (second partner in a later block) points at its own entry, and the block owning its
    /// second partner receives it once, touching ones first and each part in table order.
    #[test]
    fn plan_visits_every_pair_once_touching_first() {
        let mut rng = Rng::new(7);
        let (n, width) = (400, 4.0);
        let x: Vec<f64> = (0..n).map(|_| width * rng.uniform()).collect();
        let y: Vec<f64> = (0..n).map(|_| 4.0 * rng.uniform()).collect();
        let rad: Vec<f64> = (0..n).map(|_| 0.08 + 0.04 * rng.uniform()).collect();
        // Partners within 30 indices on (as a cell-ordered table), contacts or not.
        let (mut start, mut nbr) = (vec![0u32], Vec::new());
        for i in 0..n {
            for j in i + 1..(i + 30).min(n) {
                if rng.uniform() < 0.2 {
                    nbr.push(j as u32);
                }
            }
            start.push(nbr.len() as u32);
        }
        assert!(well_formed_table(&start, &nbr, n));
        let at = Touching {
            x: &x,
            y: &y,
            rad: &rad,
            width,
        };
        let touching = |k: usize, i: usize| at.pair(i, nbr[k] as usize);
        let row_of = |k: usize| start.partition_point(|&s| s as usize <= k) - 1;
        assert!(
            (0..nbr.len()).any(|k| touching(k, row_of(k))),
            "no touching pair"
        );
        for blocks in 1..=4 {
            let plan = Plan::new(&start, &nbr, &at, n, blocks, 1);
            assert_eq!(plan.len(), blocks);
            let mut seen = vec![0; nbr.len()];
            let mut received = vec![0; plan.ext_k.len()];
            for c in 0..blocks {
                let (rows, e0) = (plan.rows[c]..plan.rows[c + 1], plan.ext_start[c]);
                let mut order = Vec::new();
                for q in plan.ord_start[c]..plan.ord_start[c + 1] {
                    let (i, j) = (plan.ord_i[q] as usize, plan.ord_j[q]);
                    let k = if j == CROSSING {
                        let e = e0 + plan.ord_k[q] as usize;
                        assert!(e < plan.ext_start[c + 1] && plan.ext_i[e] as usize == i);
                        let k = plan.ext_k[e] as usize;
                        assert!(
                            nbr[k] as usize >= rows.end,
                            "crossing pair inside the block"
                        );
                        k
                    } else {
                        assert!((j as usize) < rows.end && nbr[plan.ord_k[q] as usize] == j);
                        plan.ord_k[q] as usize
                    };
                    assert!(rows.contains(&i) && row_of(k) == i);
                    let apart = q >= plan.ord_apart[c];
                    assert_eq!(touching(k, i), !apart, "pair {k} in the wrong part");
                    order.push((apart, k));
                    seen[k] += 1;
                }
                assert!(
                    order.windows(2).all(|w| w[0] < w[1]),
                    "block {c} out of order"
                );
                let inc = &plan.incoming[c];
                let split = plan.incoming_apart[c];
                let key = |e: u32| {
                    let k = plan.ext_k[e as usize] as usize;
                    (!touching(k, row_of(k)), k)
                };
                for (o, &e) in inc.iter().enumerate() {
                    assert!(rows.contains(&(nbr[plan.ext_k[e as usize] as usize] as usize)));
                    assert_eq!(key(e).0, o >= split);
                    received[e as usize] += 1;
                }
                assert!(inc.windows(2).all(|w| key(w[0]) < key(w[1])));
            }
            assert!(
                seen.iter().all(|&s| s == 1),
                "{blocks} blocks: a pair not visited once"
            );
            assert!(
                received.iter().all(|&r| r == 1),
                "{blocks} blocks: crossing not received once"
            );
            assert_eq!(plan.ext_k.is_empty(), blocks == 1);
        }
    }
}
