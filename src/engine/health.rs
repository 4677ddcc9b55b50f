//! The health check of every step: non-finite coordinates, overlaps beyond the accepted
//! fraction of a radius, runaway kinetic energy ([`Trouble`]); and the check of a restored Verlet
//! table's form that lets the pair loops index without bounds checks.

use super::frame::{Frame, PairView};
use super::simd::compiled_for;
use super::step::Simulation;
use crate::model::law::ContactLaw;

/// What went wrong in a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TroubleKind {
    /// A position or velocity became NaN or infinite.
    NotFinite,
    /// Two disks (or a disk and a plate) overlap by more than the accepted fraction of a radius.
    Overlap,
    /// The kinetic energy grew beyond any bound the drive can explain.
    RunawayEnergy,
}

/// The first problem the health check found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trouble {
    /// Step count when it was found.
    pub step: u64,
    /// Simulation time, s.
    pub time: f64,
    /// A particle involved.
    pub particle: usize,
    /// What went wrong.
    pub kind: TroubleKind,
    /// The offending value (coordinate, overlap/radius or kinetic energy per mass).
    pub value: f64,
}

impl<L: ContactLaw> Simulation<L> {
    /// The per-step health check: non-finite coordinates, excessive overlap. O(N) additions,
    /// vectorised; the slow search for the culprit runs only once something is wrong.
    /// `finite`: whether x, y and ẏ are all finite, when the step already found out.
    pub(super) fn inspect(&mut self, finite: Option<bool>) {
        if self.trouble.is_some() {
            return;
        }
        let finite = finite.unwrap_or_else(|| {
            let p = &self.p;
            all_finite(&p.x.r[0]) & all_finite(&p.y.r[0]) & all_finite(&p.y.r[1])
        });
        if !finite {
            let p = &self.p;
            let i = (0..p.len())
                .find(|&i| {
                    !(p.x.value(i).is_finite()
                        && p.y.value(i).is_finite()
                        && p.y.r[1][i].is_finite())
                })
                .unwrap_or(0);
            self.trouble = Some(Trouble {
                step: self.steps,
                time: self.time,
                particle: i,
                kind: TroubleKind::NotFinite,
                value: p.y.value(i),
            });
        } else if self.steps % 1024 == 0 && self.max_specific_ke.is_finite() {
            let e = self.energy();
            let ke = (e.kinetic + e.rotational) / self.p.total_mass();
            if ke > self.max_specific_ke {
                self.trouble = Some(Trouble {
                    step: self.steps,
                    time: self.time,
                    particle: 0,
                    kind: TroubleKind::RunawayEnergy,
                    value: ke,
                });
            }
        }
        if self.trouble.is_none() && self.worst_overlap.0 > self.max_overlap {
            let (ratio, i) = self.worst_overlap;
            self.trouble = Some(Trouble {
                step: self.steps,
                time: self.time,
                particle: i,
                kind: TroubleKind::Overlap,
                value: ratio,
            });
        }
    }

    /// Record the pair loop's largest overlap ratio, `worst`. The loop keeps the ratio alone
    /// (keeping its particle as well cost ≈ 5 % of a step at N = 1,000); when it is one the
    /// health check will report, the particle is found here by a second look at the table (the
    /// predicted positions are still those the loop saw): the smallest first partner of the
    /// pairs at that ratio, whatever the visiting order or the split between threads.
    pub(super) fn found_overlap(&mut self, worst: f64) {
        let i = if worst > self.max_overlap {
            self.overlapping_particle(worst)
        } else {
            0
        };
        self.worst_overlap = (worst, i);
    }

    /// The smallest first partner i of a touching pair whose overlap ratio is `ratio`, computed
    /// exactly as the pair loop does (0 if there is none).
    fn overlapping_particle(&self, ratio: f64) -> usize {
        let p = &self.p;
        let (start, nbr) = (&self.nb.start, &self.nb.nbr);
        let v = PairView::new(&p.x, &p.y, &p.theta, &p.radius, &self.law, self.dt);
        (0..p.len())
            .find(|&i| {
                let pi = v.particle(i);
                (start[i] as usize..start[i + 1] as usize).any(|k| {
                    let j = nbr[k] as usize;
                    let dx = (pi.x - v.x0[j]) + self.pair_shift[k];
                    let dy = pi.y - v.y0[j];
                    let (d2, sum) = (dx * dx + dy * dy, pi.a + v.rad[j]);
                    d2 < sum * sum && Frame::of([dx, dy, d2, sum], pi.a, v.rad[j]).ratio == ratio
                })
            })
            .unwrap_or(0)
    }
}

/// True when the Verlet table is well formed for `n` particles: n + 1 row starts, ordered, from 0
/// to the table's length, and every partner index below `n`. The pair kernels read and write
/// the per-pair and per-particle arrays by it without bounds checks; the engine's own builds
/// make such tables, so this runs only on a table from outside ([`Simulation::restore`]).
pub(super) fn well_formed_table(start: &[u32], nbr: &[u32], n: usize) -> bool {
    start.len() == n + 1
        && start[0] == 0
        && start[n] as usize == nbr.len()
        && start.windows(2).all(|w| w[0] <= w[1])
        && nbr.iter().all(|&j| (j as usize) < n)
}

compiled_for! {
    /// True when every value is finite: x − x is 0 for a finite x and NaN otherwise, so a sum of
    /// them (in four lanes, so it vectorises) is 0 or NaN, whatever the values' size or order.
    pub(super) fn all_finite(v: &[f64]) -> bool = finite_lanes;
    // The same loop compiled for AVX2, chosen at run time (the same answer).
    unsafe fn finite_avx2 for "avx2"
}

#[inline(always)]
#[allow(clippy::eq_op)] // x − x is the point: 0 or NaN
fn finite_lanes(v: &[f64]) -> bool {
    // Sixteen lanes, so that four vectors add side by side: with four (one AVX2 vector) the
    // loop waited on one addition's latency per four values (≈ 2.5 % of a step at N = 1,000).
    let mut acc = [0.0f64; 16];
    let mut it = v.chunks_exact(16);
    for c in &mut it {
        for l in 0..16 {
            acc[l] += c[l] - c[l];
        }
    }
    let rest: f64 = it.remainder().iter().map(|x| x - x).sum();
    acc.iter().sum::<f64>() + rest == 0.0
}

#[cfg(test)]
mod tests {
    use super::well_formed_table;

    /// The pair loop keeps only the largest overlap ratio; beyond `max_overlap` the particle is
    /// looked up afterwards. Two disks pushed 0.6 of the smaller radius into each other (a
    /// ratio computed here from the positions) must be found, by value and by particle, in the
    /// row loop and in the plan's order on one and on two blocks; below the limit no particle
    /// is named.
    #[test]
    fn the_deepest_overlap_is_found_with_its_particle() {
        for (first_from, threads) in [(usize::MAX, 1), (0, 1), (0, 2)] {
            let mut sim = crate::engine::test_bed::lattice_bed(300, 3.0, 1);
            sim.touching_first_from = first_from;
            sim.parallel_min = 0;
            let (a, b) = (17, 230);
            let (ra, rb) = (sim.p.radius[a], sim.p.radius[b]);
            let want = 0.6;
            // b to the right of a, at the distance that gives overlap / min(ra, rb) = want.
            let d = ra + rb - want * ra.min(rb);
            let (xa, ya) = (sim.p.x.r[0][a], sim.p.y.r[0][a]);
            sim.p.x.r[0][b] = (xa + d).rem_euclid(sim.width);
            sim.p.y.r[0][b] = ya;
            sim.rebuild();
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| sim.forces(0.0));
            let (ratio, i) = sim.worst_overlap;
            let what = format!("touching_first_from {first_from}, {threads} thread(s)");
            assert!((ratio - want).abs() < 1e-9, "{what}: ratio {ratio}");
            assert!(i == a || i == b, "{what}: particle {i}, not {a} or {b}");
            sim.max_overlap = 0.7;
            pool.install(|| sim.forces(0.0));
            assert_eq!(sim.worst_overlap, (ratio, 0), "{what}: below the limit");
        }
    }

    /// A well-formed table of 30 rows passes; a partner ≥ n, a row start out of order or a
    /// missing row start is refused.
    #[test]
    fn verlet_table_check_refuses_malformed_tables() {
        let n = 30;
        let start: Vec<u32> = (0..=n as u32).map(|i| 2 * i).collect();
        let nbr: Vec<u32> = (0..2 * n as u32)
            .map(|k| (k / 2 + 1).min(n as u32 - 1))
            .collect();
        assert!(well_formed_table(&start, &nbr, n));
        for bad in [3, 2 * n - 1] {
            let mut b = nbr.clone();
            b[bad] = n as u32;
            assert!(
                !well_formed_table(&start, &b, n),
                "partner n at {bad} accepted"
            );
        }
        for bad in [5, n - 1] {
            let mut s = start.clone();
            s[bad] = s[bad + 1] + 1;
            assert!(
                !well_formed_table(&s, &nbr, n),
                "row start {bad} out of order accepted"
            );
        }
        assert!(
            !well_formed_table(&start[..n], &nbr, n),
            "a row start missing"
        );
    }
}
