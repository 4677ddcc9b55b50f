//! The block loop: the pair forces of a bed cut into one block of rows per thread, the pairs
//! crossing a block boundary evaluated first, the plates' contacts taken by each block; and the
//! choice between it and the row loop ([`Simulation::pair_forces`]).

use super::energy::Ledger;
use super::frame::{PairK, PairView};
use super::lanes::{touching_lanes, LANES};
use super::plan::{Plan, Touching, CROSSING};
use super::plates::{plate_rows, sum_in_order, PlateJob, PlateRows};
use super::rows::{row_pairs, Rows};
use super::simd::compiled_for;
use super::step::Simulation;
use crate::model::law::ContactLaw;

impl<L: ContactLaw> Simulation<L> {
    /// Gravity and the pair forces, into `p.fx`, `p.fy`, `p.torque` (overwritten). Below
    /// [`Simulation::set_touching_first_from`] particles the rows run in table order on this thread
    /// ([`row_pairs`]). From there on the pairs are visited in the [`Plan`]'s order — those
    /// touching at the build first, then the others — and the rows cut into one block per
    /// thread (one block when serial); a block's task owns its particles' forces and its rows'
    /// pairs. A pair whose second partner lies in a later block ("crossing") is evaluated first
    /// (pass 1, into `ext_buf`); pass 2 then, per block, starts its particles from gravity,
    /// receives the touching crossing forces of earlier blocks, visits its touching pairs,
    /// receives the other crossing forces, visits its other pairs, taking its own crossing pairs
    /// from the buffer. Every particle thus gets the same terms in the same order as in one
    /// serial sweep over the plan: bit-identical for any number of threads. With several blocks
    /// each block then adds its particles' contacts with the `plates` (as the serial
    /// [`Simulation::plate_forces`] would after the loop, in the same order) and the plates'
    /// total forces (bottom, top; dyn) are returned; otherwise `None`, the plates left to the
    /// caller.
    /// `law` is the simulation's own, resolved to its concrete type ([`ContactLaw::visit`]);
    /// `wall` the same law with the plates' constants.
    pub(super) fn pair_forces<
        M: ContactLaw,
        const FRICTION: bool,
        const LEDGER: bool,
        const ONSET: bool,
    >(
        &mut self,
        law: M,
        wall: M,
        plates: [PlateJob; 2],
    ) -> Option<[f64; 2]> {
        use rayon::prelude::*;
        let n = self.p.radius.len();
        // (The ledger's sums would depend on the split: with it the loop stays serial.)
        let blocks = if !LEDGER && self.parallel() {
            rayon::current_num_threads().min(n.div_ceil(64)).max(1)
        } else {
            1
        };
        // The table is the engine's own (a build, or a restore that checked it: `access`), for
        // these n particles, which is what lets the loops below index by it unchecked.
        let nb = &mut self.nb;
        if n < self.touching_first_from {
            let m = nb.nbr.len();
            let p = &mut self.p;
            let v = PairView::new(&p.x, &p.y, &p.theta, &p.radius, &law, self.dt);
            let f = Forces {
                fx: &mut p.fx[..n],
                fy: &mut p.fy[..n],
                tq: &mut p.torque[..n],
                first: 0,
            };
            let rows = Rows {
                start: &nb.start[..n + 1],
                nbr: &nb.nbr[..m],
                pair_me: &self.pair_me[..m],
                pair_shift: &self.pair_shift[..m],
                shear: &mut nb.shear[..m],
                mass: &p.mass[..n],
                g: self.gravity,
            };
            let (worst, l) = row_pairs::<FRICTION, LEDGER, ONSET>(&v, &law, rows, f);
            self.found_overlap(worst);
            if let Some(total) = self.ledger.as_mut() {
                total.damping += l.damping;
                total.friction += l.friction;
            }
            return None;
        }
        if self.plan.builds != nb.builds || self.plan.len() != blocks || self.plan.rows[blocks] != n
        {
            let at_build = Touching {
                x: &nb.x_ref,
                y: &nb.y_ref,
                rad: &self.p.radius,
                width: self.width,
            };
            self.plan = Plan::new(&nb.start, &nb.nbr, &at_build, n, blocks, nb.builds);
        }
        let plan = &self.plan;
        let m = nb.nbr.len();
        self.ext_buf.resize(plan.ext_k.len(), [0.0; 3]);
        let p = &mut self.p;
        let v = PairView::new(&p.x, &p.y, &p.theta, &p.radius, &law, self.dt);
        let t = Tables {
            start: &nb.start[..n + 1],
            nbr: &nb.nbr[..m],
            pair_me: &self.pair_me[..m],
            pair_shift: &self.pair_shift[..m],
            plan,
        };
        let g = self.gravity;
        let pair_lens = || {
            plan.rows
                .windows(2)
                .map(|r| (t.start[r[1]] - t.start[r[0]]) as usize)
        };
        let row_lens = || plan.rows.windows(2).map(|r| r[1] - r[0]);
        if blocks == 1 {
            // One block, no crossing pairs (no splitting, no allocation per step).
            let f = Forces {
                fx: &mut p.fx[..n],
                fy: &mut p.fy[..n],
                tq: &mut p.torque[..n],
                first: 0,
            };
            let block = BlockJob {
                c: 0,
                shear: &mut nb.shear[..m],
                ext: &[],
                f,
                mass: &p.mass[..n],
                g,
            };
            let (worst, l) = block_pairs::<FRICTION, LEDGER, ONSET, false>(&v, &law, &t, block);
            self.found_overlap(worst);
            if let Some(total) = self.ledger.as_mut() {
                total.damping += l.damping;
                total.friction += l.friction;
            }
            return None;
        }
        // Several blocks (never with the ledger, see above).
        let mut shear = split_by(&mut nb.shear[..m], pair_lens());
        let mut found: Vec<f64> = Vec::with_capacity(2 * blocks);
        if !plan.ext_k.is_empty() {
            let ext = split_by(
                &mut self.ext_buf,
                plan.ext_start.windows(2).map(|e| e[1] - e[0]),
            );
            let cross = |(c, (shear, ext)): (usize, (&mut &mut [f64], &mut [[f64; 3]]))| {
                crossing_pairs::<FRICTION, ONSET>(&v, &law, &t, c, shear, ext)
            };
            // Tens of pairs take less than handing them to the other threads and waiting for
            // them (the same values either way: each pair's force is its own).
            if plan.ext_k.len() < CROSSING_ON_THREADS {
                found.extend(shear.iter_mut().zip(ext).enumerate().map(cross));
            } else {
                found.par_extend(shear.par_iter_mut().zip(ext).enumerate().map(cross));
            }
        }
        let ext = &self.ext_buf[..];
        // Each block also takes its particles' plate contacts once its pairs are done (a
        // particle's pair forces are then complete): the plates' candidate lists are sorted, so
        // each block's are one piece of them. Serially, after the loop, they cost twice as much
        // on two threads as on one (the block's force lines travel to the other core and back).
        // Where each block's candidates start in the plates' lists (and where the lists end).
        let at = |list: &[u32]| -> Vec<usize> {
            let start = |r: usize| list.partition_point(|&i| (i as usize) < r);
            plan.rows.iter().map(|&r| start(r)).collect()
        };
        let (b_at, t_at) = (at(&nb.bottom), at(&nb.top));
        let lens = |at: &[usize]| at.windows(2).map(|w| w[1] - w[0]).collect::<Vec<_>>();
        let n_b = nb.bottom.len();
        self.plate_fy.clear();
        self.plate_fy.resize(n_b + nb.top.len(), 0.0);
        let (b_fy, t_fy) = self.plate_fy.split_at_mut(n_b);
        let plate_parts = split_by(&mut nb.bottom_shear[..n], row_lens())
            .into_iter()
            .zip(split_by(&mut nb.top_shear[..n], row_lens()))
            .zip(split_by(b_fy, lens(&b_at).into_iter()))
            .zip(split_by(t_fy, lens(&t_at).into_iter()));
        let (bottom, top) = (&nb.bottom[..], &nb.top[..]);
        let parts: Vec<_> = split_by(&mut p.fx[..n], row_lens())
            .into_iter()
            .zip(split_by(&mut p.fy[..n], row_lens()))
            .zip(split_by(&mut p.torque[..n], row_lens()))
            .zip(shear)
            .zip(plate_parts)
            .map(|((((fx, fy), tq), shear), plate)| (fx, fy, tq, shear, plate))
            .collect();
        let mass = &p.mass[..n];
        let done: Vec<_> = parts
            .into_par_iter()
            .enumerate()
            .map(|(c, (fx, fy, tq, shear, plate))| {
                let (first, len) = (plan.rows[c], fx.len());
                let f = Forces {
                    fx: &mut *fx,
                    fy: &mut *fy,
                    tq: &mut *tq,
                    first,
                };
                let block = BlockJob {
                    c,
                    shear,
                    ext,
                    f,
                    mass: &mass[first..first + len],
                    g,
                };
                let pairs = block_pairs::<FRICTION, false, ONSET, true>(&v, &law, &t, block).0;
                let mut f = Forces { fx, fy, tq, first };
                let (((b_shear, t_shear), b_fy), t_fy) = plate;
                let [bottom, top] = [
                    (plates[0], &bottom[b_at[c]..b_at[c + 1]], b_shear, b_fy),
                    (plates[1], &top[t_at[c]..t_at[c + 1]], t_shear, t_fy),
                ]
                .map(|(plate, list, shear, fy)| {
                    let job = PlateRows { list, shear, fy };
                    plate_rows(&v, &wall, mass, plate, FRICTION, job, &mut f, None)
                });
                (pairs, bottom, top)
            })
            .collect();
        let worst = found
            .into_iter()
            .chain(done.iter().map(|d| d.0))
            .fold(0.0, |a, w| if w > a { w } else { a });
        self.found_overlap(worst);
        // The plates' deepest contacts in list order (bottom, then top), after the pairs'.
        for d in done.iter().map(|d| d.1).chain(done.iter().map(|d| d.2)) {
            if d.0 > self.worst_overlap.0 {
                self.worst_overlap = d;
            }
        }
        let (b_fy, t_fy) = self.plate_fy.split_at(n_b);
        Some([sum_in_order(b_fy), sum_in_order(t_fy)])
    }
}

/// The per-step tables the pair loop reads: the Verlet rows, the pairs' effective masses and the
/// split.
pub(super) struct Tables<'a> {
    pub(super) start: &'a [u32],
    pub(super) nbr: &'a [u32],
    pub(super) pair_me: &'a [f64],
    pub(super) pair_shift: &'a [f64],
    pub(super) plan: &'a Plan,
}

/// One block's share of the force arrays: particles `first..first + fx.len()`.
pub(super) struct Forces<'a> {
    pub(super) fx: &'a mut [f64],
    pub(super) fy: &'a mut [f64],
    pub(super) tq: &'a mut [f64],
    pub(super) first: usize,
}

impl Forces<'_> {
    /// Add (F_x, F_y) and the torque to particle `i`.
    ///
    /// # Safety
    /// `i − first` must be below the block's length.
    #[inline(always)]
    pub(super) unsafe fn add_unchecked<const FRICTION: bool>(
        &mut self,
        i: usize,
        f_x: f64,
        f_y: f64,
        torque: f64,
    ) {
        let o = i - self.first;
        *self.fx.get_unchecked_mut(o) += f_x;
        *self.fy.get_unchecked_mut(o) += f_y;
        if FRICTION {
            *self.tq.get_unchecked_mut(o) += torque;
        }
    }

    /// [`Forces::react`] without the check.
    ///
    /// # Safety
    /// `j − first` must be below the block's length.
    #[inline(always)]
    pub(super) unsafe fn react_unchecked<const FRICTION: bool>(
        &mut self,
        j: usize,
        f_x: f64,
        f_y: f64,
        torque: f64,
    ) {
        let o = j - self.first;
        *self.fx.get_unchecked_mut(o) -= f_x;
        *self.fy.get_unchecked_mut(o) -= f_y;
        if FRICTION {
            *self.tq.get_unchecked_mut(o) += torque;
        }
    }

    /// Subtract (F_x, F_y) from particle `j` and add its torque `a_j F_s`, when `j` is in the
    /// block (else panic: the table does not match the plan).
    #[inline(always)]
    fn react<const FRICTION: bool>(&mut self, j: usize, f_x: f64, f_y: f64, torque: f64) {
        let o = j.wrapping_sub(self.first);
        assert!(o < self.fx.len(), "Verlet table out of step with its split");
        // SAFETY: o < fx.len() (just checked) = fy.len() = tq.len() (one split of each).
        unsafe {
            *self.fx.get_unchecked_mut(o) -= f_x;
            *self.fy.get_unchecked_mut(o) -= f_y;
            if FRICTION {
                *self.tq.get_unchecked_mut(o) += torque;
            }
        }
    }
}

/// Pass 1 of the pair loop for block `c`: its crossing pairs, forces into `out`. `shear` holds
/// the block's pairs' δs. Returns the largest overlap ratio.
fn crossing_pairs<const FRICTION: bool, const ONSET: bool>(
    v: &PairView,
    law: &impl ContactLaw,
    t: &Tables,
    c: usize,
    shear: &mut [f64],
    out: &mut [[f64; 3]],
) -> f64 {
    let plan = t.plan;
    let k0 = t.start[plan.rows[c]] as usize;
    let e0 = plan.ext_start[c];
    let mut worst = 0.0;
    let mut ledger = Ledger::default();
    for (o, f) in out.iter_mut().enumerate() {
        let (k, i) = (plan.ext_k[e0 + o] as usize, plan.ext_i[e0 + o] as usize);
        *f = v
            .pair::<FRICTION, false, ONSET>(
                law,
                &v.particle(i),
                t.nbr[k] as usize,
                PairK {
                    m_e: t.pair_me[k],
                    shift: t.pair_shift[k],
                },
                &mut shear[k - k0],
                &mut worst,
                &mut ledger,
            )
            .map_or([0.0; 3], |(a, b, c)| [a, b, c]);
    }
    worst
}

/// One block's share of pass 2: block number `c`, its pairs' δs `shear` (cm), the crossing
/// forces `ext` of pass 1 (dyn), its force arrays `f`, its particles' masses (g) and gravity
/// `g` (cm/s²).
pub(super) struct BlockJob<'a> {
    pub(super) c: usize,
    pub(super) shear: &'a mut [f64],
    pub(super) ext: &'a [[f64; 3]],
    pub(super) f: Forces<'a>,
    pub(super) mass: &'a [f64],
    pub(super) g: f64,
}

/// Pass 2 of the pair loop for one block: its particles start from gravity, then its pairs run
/// in the plan's order (crossing pairs' forces from `ext`), the crossing forces the block
/// receives inserted where that order puts them.
fn block_pairs<const FRICTION: bool, const LEDGER: bool, const ONSET: bool, const CROSS: bool>(
    v: &PairView,
    law: &impl ContactLaw,
    t: &Tables,
    block: BlockJob,
) -> (f64, Ledger) {
    let laned = FRICTION && !LEDGER && !ONSET;
    #[cfg(target_arch = "x86_64")]
    if laned && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { block_pairs_avx2::<CROSS>(v, law, t, block) };
    }
    if laned {
        block_pairs_kernel::<true, false, false, CROSS, true>(v, law, t, block)
    } else {
        block_pairs_kernel::<FRICTION, LEDGER, ONSET, CROSS, false>(v, law, t, block)
    }
}

compiled_for! {
    /// [`block_pairs`] compiled for AVX2, where [`touching_lanes`] runs four lanes in one vector
    /// (the baseline's two-wide code gained nothing). Only the vector width differs (no FMA
    /// contraction): bit-identical to the baseline copy.
    "avx2": fn block_pairs_avx2<const CROSS: bool>(
        v: &PairView,
        law: &impl ContactLaw,
        t: &Tables,
        block: BlockJob,
    ) -> (f64, Ledger) = block_pairs_kernel::<true, false, false, CROSS, true>
}

/// [`block_pairs`]'s body (inlined into each compiled copy); `LANED` (with friction, without
/// the ledger and the onset correction) runs the touching visits four at a time
/// ([`touching_lanes`]), else one by one.
#[inline(always)]
pub(super) fn block_pairs_kernel<
    const FRICTION: bool,
    const LEDGER: bool,
    const ONSET: bool,
    const CROSS: bool,
    const LANED: bool,
>(
    v: &PairView,
    law: &impl ContactLaw,
    t: &Tables,
    block: BlockJob,
) -> (f64, Ledger) {
    let BlockJob {
        c,
        shear,
        ext,
        mut f,
        mass,
        g,
    } = block;
    let plan = t.plan;
    f.fx.fill(0.0);
    f.tq.fill(0.0);
    for (fy, m) in f.fy.iter_mut().zip(mass) {
        *fy = -m * g;
    }
    let (rows, k0) = (
        plan.rows[c]..plan.rows[c + 1],
        t.start[plan.rows[c]] as usize,
    );
    let (ord, apart) = (plan.ord_start[c]..plan.ord_start[c + 1], plan.ord_apart[c]);
    assert!(t.start[rows.end] as usize - k0 == shear.len() && rows.end <= v.rad.len());
    assert!(rows.len() == f.fx.len() && f.fx.len() == f.fy.len() && f.fy.len() == f.tq.len());
    assert!(ord.end <= plan.ord_i.len() && ord.end <= plan.ord_j.len());
    assert!(ord.end <= plan.ord_k.len() && (ord.start..=ord.end).contains(&apart));
    let mut worst = 0.0;
    let mut ledger = Ledger::default();
    let receive = |f: &mut Forces, part: &[u32]| {
        for &e in part {
            let j = t.nbr[plan.ext_k[e as usize] as usize] as usize;
            let [f_x, f_y, f_s] = ext[e as usize];
            f.react::<FRICTION>(j, f_x, f_y, v.rad[j] * f_s);
        }
    };
    let (incoming, split) = if CROSS {
        (&plan.incoming[c][..], plan.incoming_apart[c])
    } else {
        (&[][..], 0)
    };
    // The block's own crossing pairs' forces (a visit's index for one is its place here).
    let own_ext = if CROSS {
        &ext[plan.ext_start[c]..plan.ext_start[c + 1]]
    } else {
        &[][..]
    };
    receive(&mut f, &incoming[..split]);
    let mut q0 = ord.start;
    if LANED && FRICTION && !LEDGER && !ONSET {
        while q0 + LANES <= apart {
            touching_lanes::<CROSS>(v, law, t, q0, k0, shear, own_ext, &mut f, &mut worst);
            q0 += LANES;
        }
    }
    let mut visits = |qs: std::ops::Range<usize>, f: &mut Forces| {
        for q in qs {
            visit::<FRICTION, LEDGER, ONSET, CROSS>(
                v,
                law,
                t,
                q,
                k0,
                shear,
                own_ext,
                f,
                &mut worst,
                &mut ledger,
            );
        }
    };
    visits(q0..apart, &mut f);
    receive(&mut f, &incoming[split..]);
    visits(apart..ord.end, &mut f);
    (worst, ledger)
}

/// Visit `q` of the plan (within the block whose pairs' δs are `shear`, from pair `k0` on):
/// the pair's forces on both partners, or a crossing pair's on its first from `ext`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn visit<const FRICTION: bool, const LEDGER: bool, const ONSET: bool, const CROSS: bool>(
    v: &PairView,
    law: &impl ContactLaw,
    t: &Tables,
    q: usize,
    k0: usize,
    shear: &mut [f64],
    ext: &[[f64; 3]],
    f: &mut Forces,
    worst: &mut f64,
    ledger: &mut Ledger,
) {
    let plan = t.plan;
    // SAFETY: q lies in the block's visits (asserted by the caller). The plan was made from the
    // engine's own table for these n particles (see `pair_forces`): every i and j is a particle
    // of the block (j < the block's end, i at least its start), and k a pair of the block's rows
    // (k − k0 < shear.len()) or, for a crossing pair, a place in `ext`.
    let (i, j, k) = unsafe {
        (
            *plan.ord_i.get_unchecked(q) as usize,
            *plan.ord_j.get_unchecked(q),
            *plan.ord_k.get_unchecked(q) as usize,
        )
    };
    let pi = v.particle(i);
    if CROSS && j == CROSSING {
        let [f_x, f_y, f_s] = ext[k];
        // SAFETY: i is in the block (above).
        unsafe { f.add_unchecked::<FRICTION>(i, f_x, f_y, pi.a * f_s) };
        return;
    }
    let j = j as usize;
    // SAFETY: as above.
    let (shear, pair) = unsafe {
        let pair = PairK {
            m_e: *t.pair_me.get_unchecked(k),
            shift: *t.pair_shift.get_unchecked(k),
        };
        (shear.get_unchecked_mut(k - k0), pair)
    };
    let Some((f_x, f_y, f_s)) =
        v.pair::<FRICTION, LEDGER, ONSET>(law, &pi, j, pair, shear, worst, ledger)
    else {
        return;
    };
    // SAFETY: i and j are in the block (above), j < n = the length of rad.
    unsafe {
        f.add_unchecked::<FRICTION>(i, f_x, f_y, pi.a * f_s);
        let torque = v.rad.get_unchecked(j) * f_s;
        f.react_unchecked::<FRICTION>(j, f_x, f_y, torque);
    }
}

/// From this many pairs crossing a block boundary the parallel pair loop evaluates them on all
/// threads (its pass 1), below on the calling thread. Two threads at N = 10⁴ in spatial order:
/// 6–47 crossing pairs per build in the relaxation; the pass took 5–6 µs a step on both threads
/// (a region waits for its slower block), 4.1 on one (scratch timers; the settled bed's 1.5–2.6
/// → 1.1 µs). A bed in random order (≈ 1,450 at N = 10⁴) takes the threads.
const CROSSING_ON_THREADS: usize = 512;

/// `v` cut into consecutive pieces of the given lengths.
fn split_by<T>(v: &mut [T], lens: impl Iterator<Item = usize>) -> Vec<&mut [T]> {
    let mut out = Vec::new();
    let mut rest = v;
    for len in lens {
        let (now, later) = std::mem::take(&mut rest).split_at_mut(len);
        out.push(now);
        rest = later;
    }
    out
}
