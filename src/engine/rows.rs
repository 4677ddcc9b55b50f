//! The row loop: the pair forces of a small bed, the rows in table order on one thread.

use super::blocks::Forces;
use super::energy::Ledger;
use super::frame::{PairK, PairView};
use super::simd::compiled_for;
use crate::model::law::ContactLaw;

/// The whole table, for the row loop: rows `start`, partners `nbr`, effective masses `pair_me`
/// (g) and δs `shear` (cm) per pair; the particles' masses (g) and gravity `g` (cm/s²).
pub(super) struct Rows<'a> {
    pub(super) start: &'a [u32],
    pub(super) nbr: &'a [u32],
    pub(super) pair_me: &'a [f64],
    pub(super) pair_shift: &'a [f64],
    pub(super) shear: &'a mut [f64],
    pub(super) mass: &'a [f64],
    pub(super) g: f64,
}

compiled_for! {
    /// The pair loop of a small bed, one thread: gravity, then the rows in table order, each
    /// row's own terms summed aside and added at its end. Below
    /// [`Simulation::set_touching_first_from`](super::step::Simulation::set_touching_first_from)
    /// particles the CPU learns the whole table's touch pattern, and this loop beats the plan's
    /// visits (BENCHMARKS.md, row "Touching pairs first"). Compiled for AVX2 where the CPU has it
    /// ([`row_pairs_avx2`]).
    pub(super) fn row_pairs<const FRICTION: bool, const LEDGER: bool, const ONSET: bool>(
        v: &PairView,
        law: &impl ContactLaw,
        rows: Rows,
        f: Forces,
    ) -> (f64, Ledger) = row_pairs_kernel;
    /// [`row_pairs`] compiled for AVX2: the same scalar code in three-operand (VEX) form, which
    /// saves the register copies of the two-operand baseline (≈ 4 % of a step at N = 1,000,
    /// BENCHMARKS.md, row "Row loop and Gear kernels compiled for AVX2"). No FMA contraction:
    /// bit-identical to the baseline copy.
    unsafe fn row_pairs_avx2 for "avx2"
}

/// [`row_pairs`]'s body (inlined into each compiled copy).
#[inline(always)]
fn row_pairs_kernel<const FRICTION: bool, const LEDGER: bool, const ONSET: bool>(
    v: &PairView,
    law: &impl ContactLaw,
    rows: Rows,
    mut f: Forces,
) -> (f64, Ledger) {
    let Rows {
        start,
        nbr,
        pair_me,
        pair_shift,
        shear,
        mass,
        g,
    } = rows;
    let n = mass.len();
    f.fx.fill(0.0);
    f.tq.fill(0.0);
    for (fy, m) in f.fy.iter_mut().zip(mass) {
        *fy = -m * g;
    }
    let m = nbr.len();
    assert!(start.len() == n + 1 && start[n] as usize == m && shear.len() == m);
    assert!(pair_me.len() == m && pair_shift.len() == m && v.rad.len() == n && f.first == 0);
    assert!(f.fx.len() == n && f.fy.len() == n && f.tq.len() == n);
    let mut worst = 0.0;
    let mut ledger = Ledger::default();
    for i in 0..n {
        let (mut fxi, mut fyi, mut ti) = (0.0, 0.0, 0.0);
        let pi = v.particle(i);
        for k in start[i] as usize..start[i + 1] as usize {
            // SAFETY: the engine's tables (`access`) have ordered rows ending at m (the length
            // of nbr, pair_me, pair_shift and shear, asserted above), and every j < n.
            let (j, shear, pair) = unsafe {
                let pair = PairK {
                    m_e: *pair_me.get_unchecked(k),
                    shift: *pair_shift.get_unchecked(k),
                };
                (
                    *nbr.get_unchecked(k) as usize,
                    shear.get_unchecked_mut(k),
                    pair,
                )
            };
            let Some((f_x, f_y, f_s)) = v.pair::<FRICTION, LEDGER, ONSET>(
                law,
                &pi,
                j,
                pair,
                shear,
                &mut worst,
                &mut ledger,
            ) else {
                continue;
            };
            fxi += f_x;
            fyi += f_y;
            if FRICTION {
                ti += pi.a * f_s;
            }
            // SAFETY: j < n (the engine's table, `access`), the length of rad and the forces.
            unsafe {
                let torque = v.rad.get_unchecked(j) * f_s;
                f.react_unchecked::<FRICTION>(j, f_x, f_y, torque);
            }
        }
        f.fx[i] += fxi;
        f.fy[i] += fyi;
        if FRICTION {
            f.tq[i] += ti;
        }
    }
    (worst, ledger)
}
