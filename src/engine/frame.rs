//! The pair view and the contact frame: what the pair and plate loops read of the particles
//! ([`PairView`]), and one touching pair's geometry, relative motion and law ([`Frame`]), the
//! same for the visits one by one and four at a time.

use super::energy::Ledger;
use crate::model::law::{ContactForce, ContactLaw};

/// The pair kernel's inputs: per-particle slices cut to one length (one bounds check on j covers
/// them all) and the step's constants.
pub(super) struct PairView<'a> {
    pub(super) x0: &'a [f64],
    pub(super) x1: &'a [f64],
    pub(super) y0: &'a [f64],
    pub(super) y1: &'a [f64],
    /// The step's increments Δx, Δy, Δθ ([`Gear::moved`](crate::model::integrate::Gear::moved)):
    /// the shear history's slip (docs/physics.md §5.1).
    pub(super) mx: &'a [f64],
    pub(super) my: &'a [f64],
    pub(super) mw: &'a [f64],
    /// Gear first orders of θ (rate × dt): the energy ledger's slip rate.
    pub(super) w1: &'a [f64],
    pub(super) rad: &'a [f64],
    pub(super) dt: f64,
    pub(super) inv_dt: f64,
    /// The law's per-step constant ([`ContactLaw::damp`]: γ_n/dt, 1/s², for Cundall–Strack).
    pub(super) damp: f64,
}

/// Particle i's values, read once per row: position (cm), Gear first orders Δx₁, Δy₁ (cm),
/// the step's increments Δx, Δy (cm) and a Δθ (cm), and radius a (cm).
pub(super) struct PairI {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) x1: f64,
    pub(super) y1: f64,
    pub(super) mx: f64,
    pub(super) my: f64,
    pub(super) aw: f64,
    /// a Δθ₁ (cm), the ledger's rolling term.
    pub(super) aw1: f64,
    pub(super) a: f64,
}

/// A listed pair's constants for the step: its effective mass m_i m_j/(m_i + m_j) (g) and x
/// image shift (cm, [`Simulation::pair_shift`](super::step::Simulation::pair_shift)).
#[derive(Clone, Copy)]
pub(super) struct PairK {
    pub(super) m_e: f64,
    pub(super) shift: f64,
}

impl<'a> PairView<'a> {
    pub(super) fn new(
        x: &'a crate::model::integrate::Gear,
        y: &'a crate::model::integrate::Gear,
        th: &'a crate::model::integrate::Gear,
        rad: &'a [f64],
        law: &impl ContactLaw,
        dt: f64,
    ) -> Self {
        let n = rad.len();
        PairView {
            x0: &x.r[0][..n],
            x1: &x.r[1][..n],
            y0: &y.r[0][..n],
            y1: &y.r[1][..n],
            mx: &x.moved[..n],
            my: &y.moved[..n],
            mw: &th.moved[..n],
            w1: &th.r[1][..n],
            rad,
            dt,
            inv_dt: 1.0 / dt,
            damp: law.damp(dt),
        }
    }

    /// Particle `i`'s values (panics unless i < n).
    #[inline(always)]
    pub(super) fn particle(&self, i: usize) -> PairI {
        assert!(i < self.rad.len());
        // SAFETY: `new` cut every slice of the view to n = rad.len() > i.
        let at = |s: &[f64]| unsafe { *s.get_unchecked(i) };
        PairI {
            x: at(self.x0),
            y: at(self.y0),
            x1: at(self.x1),
            y1: at(self.y1),
            mx: at(self.mx),
            my: at(self.my),
            aw: at(self.rad) * at(self.mw),
            aw1: at(self.rad) * at(self.w1),
            a: at(self.rad),
        }
    }

    /// One pair (i, j) with its constants `pair`: `None` when apart (δs forgotten), else the
    /// force on i (dyn) and F_s.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(super) fn pair<const FRICTION: bool, const LEDGER: bool, const ONSET: bool>(
        &self,
        law: &impl ContactLaw,
        pi: &PairI,
        j: usize,
        pair: PairK,
        shear: &mut f64,
        worst: &mut f64,
        ledger: &mut Ledger,
    ) -> Option<(f64, f64, f64)> {
        debug_assert!(j < self.rad.len());
        // SAFETY: every caller passes a j from the engine's Verlet table (`access`: built by the
        // engine or checked at a restore), so j < n = the length of every slice of the view.
        let at = |s: &[f64]| unsafe { *s.get_unchecked(j) };
        let m_e = pair.m_e;
        let dx = (pi.x - at(self.x0)) + pair.shift;
        let dy = pi.y - at(self.y0);
        let aj = at(self.rad);
        let sum = pi.a + aj;
        let d2 = dx * dx + dy * dy;
        if d2 >= sum * sum {
            // (The onset variant keeps the mark of a pair apart without friction too, +0: its
            // next touch is known as one, `CundallStrack::force_step`.)
            if FRICTION || ONSET {
                if FRICTION && LEDGER {
                    // The spring's energy leaves the model with the contact: dissipated.
                    ledger.friction += law.shear_energy(0.0, pi.a * aj / sum, *shear);
                }
                *shear = 0.0; // contact over: forget δs
            }
            return None;
        }
        let c = Frame::of([dx, dy, d2, sum], pi.a, aj);
        // The largest ratio, whatever the order of the visits (its particle: `found_overlap`).
        *worst = if c.ratio > *worst { c.ratio } else { *worst };
        let c = c.moving(
            [pi.x1, pi.y1],
            [at(self.x1), at(self.y1)],
            [pi.mx, pi.my, pi.aw],
            [at(self.mx), at(self.my), aj * at(self.mw)],
        );
        let v_n = c.d_n * self.inv_dt; // (the ledger's rates)
        if FRICTION {
            // The ledger books the shear force's work on the particles at the rate the force
            // is applied with (the right-endpoint rule, as the dashpot's), the spring's energy
            // from the history (docs/physics.md §5.1): with the history's increment in its place
            // the balance missed ~1.6 % of the plate work at the paper's dt.
            let slip = if LEDGER {
                c.slip_rate(
                    [pi.x1, pi.y1, pi.aw1],
                    [at(self.x1), at(self.y1), aj * at(self.w1)],
                ) * self.inv_dt
            } else {
                0.0
            };
            let old = *shear;
            let (f_x, f_y, f) = c.force::<ONSET>(law, m_e, old, self.damp);
            *shear = f.shear;
            if LEDGER {
                let g = (c.overlap, c.r_e);
                ledger.add_contact(law, g, m_e, v_n, slip, f.f_s, old, f.shear, self.dt);
            }
            Some((f_x, f_y, f.f_s))
        } else {
            // eq. (fn), as with friction; the onset variant through the whole law, for the mark
            // its history keeps of a contact's first step (no slip, so no shear force).
            let f_n = if ONSET {
                let f =
                    law.force_step::<ONSET>(c.overlap, c.r_e, c.d_n, 0.0, m_e, *shear, self.damp);
                *shear = f.shear;
                f.f_n
            } else {
                law.normal_force_step::<ONSET>(c.overlap, c.r_e, c.d_n, m_e, self.damp)
            };
            if LEDGER {
                let g = (c.overlap, c.r_e);
                ledger.add_contact(law, g, m_e, v_n, 0.0, 0.0, 0.0, 0.0, self.dt);
            }
            Some((f_n * c.nx, f_n * c.ny, 0.0))
        }
    }
}

/// A touching pair's contact frame and relative motion: what the law needs, computed once for
/// the one-by-one visits (`PairView::pair`) and the lanes (`touching_lanes`) alike, so that
/// both give the same bits.
pub(super) struct Frame {
    /// n̂ = (R_i − R_j)/|R_i − R_j|.
    pub(super) nx: f64,
    pub(super) ny: f64,
    /// a_i + a_j − |R_i − R_j|, cm.
    pub(super) overlap: f64,
    /// Overlap / the smaller radius.
    pub(super) ratio: f64,
    /// Effective radius a_i a_j/(a_i + a_j), cm (a law that does not use it leaves it to the
    /// compiler to drop).
    pub(super) r_e: f64,
    /// This step's normal approach v·n̂ dt, cm.
    pub(super) d_n: f64,
    /// This step's slip along ŝ (n̂ turned clockwise by π/2), rolling included, from the
    /// increments over the step (docs/physics.md §5.1), cm.
    pub(super) d_s: f64,
}

impl Frame {
    /// The geometry, from `[dx, dy, dx² + dy², a_i + a_j]` (cm, cm²) and the radii (cm); the
    /// motion is filled in by [`Frame::moving`].
    #[inline(always)]
    pub(super) fn of(geo: [f64; 4], ai: f64, aj: f64) -> Frame {
        let [dx, dy, d2, sum] = geo;
        let d = d2.sqrt();
        // 1/d as d/d²: the division no longer waits for the square root, which shortens a
        // contact's longest chain of latencies (1.07–1.10× a whole step at N = 1,000, 1.04× at
        // 10⁴, BENCHMARKS.md, row "1/d as d·(1/d²)"); within 2 ulp of 1/d.
        let inv_d = d * (1.0 / d2);
        let overlap = sum - d;
        Frame {
            nx: dx * inv_d,
            ny: dy * inv_d,
            overlap,
            ratio: overlap / if ai < aj { ai } else { aj },
            r_e: ai * aj / sum,
            d_n: 0.0,
            d_s: 0.0,
        }
    }

    /// With this step's relative motion: the normal approach from each partner's velocity
    /// `[Δx₁, Δy₁]` (its Gear first orders, rate × dt; cm) — the dashpot's rate at the force's
    /// instant — and the slip from its increments over the step `[Δx, Δy, a Δθ]` (cm,
    /// [`Gear::moved`](crate::model::integrate::Gear::moved)): the shear spring's history is an
    /// integral over the step, which the increments give at the predictor's order, where the
    /// end-of-step rate × dt is a one-sided (first-order) rule (docs/physics.md §5.1).
    #[inline(always)]
    pub(super) fn moving(self, vi: [f64; 2], vj: [f64; 2], i: [f64; 3], j: [f64; 3]) -> Frame {
        let ([x1i, y1i], [x1j, y1j]) = (vi, vj);
        let ([mxi, myi, awi], [mxj, myj, awj]) = (i, j);
        let (ux, uy) = (x1i - x1j, y1i - y1j);
        let (mx, my) = (mxi - mxj, myi - myj);
        let (sx, sy) = (self.ny, -self.nx);
        Frame {
            d_n: ux * self.nx + uy * self.ny,
            d_s: mx * sx + my * sy + (awi + awj),
            ..self
        }
    }

    /// The slip along ŝ from each partner's `[Δx₁, Δy₁, a Δθ₁]` (rate × dt, cm): the energy
    /// ledger's slip rate × dt.
    #[inline(always)]
    pub(super) fn slip_rate(&self, i: [f64; 3], j: [f64; 3]) -> f64 {
        let ([x1i, y1i, awi], [x1j, y1j, awj]) = (i, j);
        let (ux, uy) = (x1i - x1j, y1i - y1j);
        ux * self.ny - uy * self.nx + (awi + awj)
    }

    /// The law's forces in this frame (δs `shear` before the step, cm; `damp` the law's per-step
    /// constant, [`ContactLaw::damp`]): the force on i (F_x, F_y), dyn, and the law's result.
    #[inline(always)]
    pub(super) fn force<const ONSET: bool>(
        &self,
        law: &impl ContactLaw,
        m_e: f64,
        shear: f64,
        damp: f64,
    ) -> (f64, f64, ContactForce) {
        let (ov, r_e) = (self.overlap, self.r_e);
        let c = law.force_step::<ONSET>(ov, r_e, self.d_n, self.d_s, m_e, shear, damp);
        let (sx, sy) = (self.ny, -self.nx);
        (
            c.f_n * self.nx + c.f_s * sx,
            c.f_n * self.ny + c.f_s * sy,
            c,
        )
    }
}
