//! The lane loop: a block's touching visits four at a time, the law lane by lane, with the
//! same bits as the visits one by one.

use super::blocks::{Forces, Tables};
use super::frame::{Frame, PairView};
use super::plan::CROSSING;
use crate::model::law::ContactLaw;

/// Visits evaluated side by side.
pub(super) const LANES: usize = 4;

/// Visits `q0..q0 + LANES` of the plan with friction, as `visit` would make them one by one,
/// but the law for all of them at once, lane by lane (the compiler's vector code: a contact's
/// square root and divisions are most of its cost), then the forces added in the visits' order.
#[allow(clippy::too_many_arguments, clippy::neg_cmp_op_on_partial_ord)]
#[inline(always)]
pub(super) fn touching_lanes<const CROSS: bool>(
    v: &PairView,
    law: &impl ContactLaw,
    t: &Tables,
    q0: usize,
    k0: usize,
    shear: &mut [f64],
    ext: &[[f64; 3]],
    f: &mut Forces,
    worst: &mut f64,
) {
    let plan = t.plan;
    type L = [f64; LANES];
    let (mut ii, mut jj, mut kk) = ([0usize; LANES], [0u32; LANES], [0usize; LANES]);
    let (mut xi, mut yi, mut x1i, mut y1i, mut awi, mut ai): (L, L, L, L, L, L) =
        Default::default();
    let (mut xj, mut yj, mut x1j, mut y1j, mut w1j, mut aj): (L, L, L, L, L, L) =
        Default::default();
    let (mut mxi, mut myi, mut mxj, mut myj): (L, L, L, L) = Default::default();
    let (mut old, mut me, mut shift): (L, L, L) = Default::default();
    for l in 0..LANES {
        // SAFETY: as in `visit`; a crossing visit reads particle i as its partner and the
        // block's first pair (the lane's results are not used).
        unsafe {
            let q = q0 + l;
            let i = *plan.ord_i.get_unchecked(q) as usize;
            let j = *plan.ord_j.get_unchecked(q);
            let cross = CROSS && j == CROSSING;
            let (jn, kn) = if cross {
                (i, k0)
            } else {
                (j as usize, *plan.ord_k.get_unchecked(q) as usize)
            };
            ii[l] = i;
            jj[l] = j;
            kk[l] = if cross {
                *plan.ord_k.get_unchecked(q) as usize
            } else {
                kn
            };
            let at = |s: &[f64], n: usize| *s.get_unchecked(n);
            xi[l] = at(v.x0, i);
            yi[l] = at(v.y0, i);
            x1i[l] = at(v.x1, i);
            y1i[l] = at(v.y1, i);
            mxi[l] = at(v.mx, i);
            myi[l] = at(v.my, i);
            awi[l] = at(v.rad, i) * at(v.mw, i);
            ai[l] = at(v.rad, i);
            xj[l] = at(v.x0, jn);
            yj[l] = at(v.y0, jn);
            x1j[l] = at(v.x1, jn);
            y1j[l] = at(v.y1, jn);
            mxj[l] = at(v.mx, jn);
            myj[l] = at(v.my, jn);
            w1j[l] = at(v.mw, jn);
            aj[l] = at(v.rad, jn);
            old[l] = *shear.get_unchecked(kn - k0);
            me[l] = *t.pair_me.get_unchecked(kn);
            shift[l] = *t.pair_shift.get_unchecked(kn);
        }
    }
    // The law lane by lane, through the same `Frame` as `PairView::pair` (selects for its
    // branches).
    let (mut touch, mut fx, mut fy, mut fs, mut sh, mut ratio) = (
        [false; LANES],
        L::default(),
        L::default(),
        L::default(),
        L::default(),
        L::default(),
    );
    for l in 0..LANES {
        let dx = (xi[l] - xj[l]) + shift[l];
        let dy = yi[l] - yj[l];
        let sum = ai[l] + aj[l];
        let d2 = dx * dx + dy * dy;
        // (Written as `pair`'s test: a NaN distance counts as touching, and the health check
        // then stops the run.)
        touch[l] = !(d2 >= sum * sum);
        let c = Frame::of([dx, dy, d2, sum], ai[l], aj[l]).moving(
            [x1i[l], y1i[l]],
            [x1j[l], y1j[l]],
            [mxi[l], myi[l], awi[l]],
            [mxj[l], myj[l], aj[l] * w1j[l]],
        );
        ratio[l] = c.ratio;
        let (f_x, f_y, f) = c.force::<false>(law, me[l], old[l], v.damp);
        (fx[l], fy[l], fs[l], sh[l]) = (f_x, f_y, f.f_s, f.shear);
    }
    for l in 0..LANES {
        let i = ii[l];
        if CROSS && jj[l] == CROSSING {
            let [f_x, f_y, f_s] = ext[kk[l]];
            // SAFETY: i is in the block.
            unsafe { f.add_unchecked::<true>(i, f_x, f_y, ai[l] * f_s) };
            continue;
        }
        // SAFETY: as in `visit`.
        let s = unsafe { shear.get_unchecked_mut(kk[l] - k0) };
        if !touch[l] {
            *s = 0.0;
            continue;
        }
        *s = sh[l];
        *worst = if ratio[l] > *worst { ratio[l] } else { *worst };
        // SAFETY: as in `visit`.
        unsafe {
            f.add_unchecked::<true>(i, fx[l], fy[l], ai[l] * fs[l]);
            f.react_unchecked::<true>(jj[l] as usize, fx[l], fy[l], aj[l] * fs[l]);
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::engine::blocks::{block_pairs_kernel, BlockJob, Forces, Tables};
    use crate::engine::frame::PairView;
    use crate::engine::plan::{Plan, Touching};

    /// The touching visits four at a time (`touching_lanes`) give the same forces, torques, δs
    /// and largest overlap, bit for bit, as the visits one by one, on a vibrating polydisperse
    /// bed (pairs touching and apart, contacts sticking and sliding).
    #[test]
    fn laned_visits_equal_the_visits_one_by_one() {
        let sim = crate::engine::test_bed::vibrating_bed(200, 4.0, 1);
        let n = sim.p.radius.len();
        let nb = &sim.nb;
        let at = Touching {
            x: &nb.x_ref,
            y: &nb.y_ref,
            rad: &sim.p.radius,
            width: sim.width,
        };
        let plan = Plan::new(&nb.start, &nb.nbr, &at, n, 1, nb.builds);
        let v = PairView::new(
            &sim.p.x,
            &sim.p.y,
            &sim.p.theta,
            &sim.p.radius,
            &sim.law,
            sim.dt,
        );
        let t = Tables {
            start: &nb.start,
            nbr: &nb.nbr,
            pair_me: &sim.pair_me,
            pair_shift: &sim.pair_shift,
            plan: &plan,
        };
        let run = |laned: bool| {
            let (mut fx, mut fy, mut tq, mut shear) =
                (vec![0.0; n], vec![0.0; n], vec![0.0; n], nb.shear.clone());
            let f = Forces {
                fx: &mut fx,
                fy: &mut fy,
                tq: &mut tq,
                first: 0,
            };
            let block = BlockJob {
                c: 0,
                shear: &mut shear,
                ext: &[],
                f,
                mass: &sim.p.mass,
                g: sim.gravity,
            };
            let law = &sim.law;
            let (worst, _) = if laned {
                block_pairs_kernel::<true, false, false, false, true>(&v, law, &t, block)
            } else {
                block_pairs_kernel::<true, false, false, false, false>(&v, law, &t, block)
            };
            let bits = |a: &[f64]| a.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            (bits(&fx), bits(&fy), bits(&tq), bits(&shear), worst)
        };
        let (one, four) = (run(false), run(true));
        let touching = plan.ord_apart[0];
        assert!(
            touching >= 40 && plan.ord_i.len() > touching,
            "{touching} of {}",
            plan.ord_i.len()
        );
        assert!(
            one.3.iter().filter(|&&s| s != 0).count() >= 40,
            "too few contacts with δs"
        );
        assert!(one.4 > 0.0);
        assert!(
            one == four,
            "laned visits differ from the visits one by one"
        );
    }
}
