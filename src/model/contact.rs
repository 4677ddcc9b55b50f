//! The Cundall–Strack contact law (paper eqs. fn, fs, tq), as pure functions.
//!
//! One law serves particle–particle and particle–plate contacts: the caller reduces the geometry
//! to an overlap, a normal relative velocity, a slip rate at the contact point, an effective mass
//! and the shear displacement carried from the previous step. CGS units: forces in dyn, lengths
//! in cm, times in s.

/// The law's constants (the scene's `[contact]` section, paper eqs. fn, fs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CundallStrack {
    /// Normal spring k_n, dyn/cm.
    pub k_n: f64,
    /// Tangential spring k_s, dyn/cm.
    pub k_s: f64,
    /// Normal damping γ_n, 1/s (multiplied by the effective mass).
    pub gamma_n: f64,
    /// Coulomb friction coefficient μ (dimensionless).
    pub mu: f64,
    /// Cap the stored δs at μ|F_n|/k_s while sliding (Cundall & Strack 1979).
    pub shear_truncation: bool,
    /// Correct the normal force on the one step at each end of a contact for the part of the
    /// step the contact occupies (not in the paper; off by default; see [`CundallStrack::force`]).
    pub onset_correction: bool,
}

pub use crate::model::law::ContactForce;
use crate::model::law::ContactLaw;
use crate::model::laws::{Constants, FromConstants};

impl CundallStrack {
    /// Normal force of one contact along n̂ (positive = repulsive), dyn: eq. (fn), with the
    /// onset correction when it is switched on. Arguments as for [`CundallStrack::force`].
    pub fn normal_force(&self, overlap: f64, v_n: f64, m_e: f64, dt: f64) -> f64 {
        if self.onset_correction {
            self.normal_force_as::<true>(overlap, v_n, m_e, dt)
        } else {
            self.normal_force_as::<false>(overlap, v_n, m_e, dt)
        }
    }

    /// [`CundallStrack::normal_force`] with the onset switch fixed at compile time, for the pair
    /// loop (its run-time test and the truncation flag's cost ≈ 9 % of a step at N = 1,000,
    /// BENCHMARKS.md, row "Compiled variants"): `ONSET` must equal `self.onset_correction`.
    #[inline(always)]
    pub fn normal_force_as<const ONSET: bool>(
        &self,
        overlap: f64,
        v_n: f64,
        m_e: f64,
        dt: f64,
    ) -> f64 {
        self.normal_force_step::<ONSET>(overlap, v_n * dt, m_e, self.gamma_n / dt)
    }

    /// [`CundallStrack::normal_force_as`] per step: `d_n` = v_n dt is the normal approach in
    /// this step (cm), `damp` = γ_n/dt (1/s²). The pair loop keeps the Gear first orders (rate ×
    /// dt) as they are, which saves it the conversions to velocities and back. Without the
    /// contact's history, the onset variant takes an approaching contact with δ < |v_n| dt for
    /// one in its first step ([`CundallStrack::force_step`] knows from the history).
    #[inline(always)]
    pub fn normal_force_step<const ONSET: bool>(
        &self,
        overlap: f64,
        d_n: f64,
        m_e: f64,
        damp: f64,
    ) -> f64 {
        debug_assert_eq!(ONSET, self.onset_correction);
        let tau = if ONSET {
            onset_fraction(overlap, d_n, overlap < d_n.abs())
        } else {
            None
        };
        self.normal_with(overlap, d_n, m_e, damp, tau)
    }

    /// eq. (fn): linear spring plus dashpot on the normal relative velocity (γ_n m_e v_n =
    /// γ_n/dt · m_e · v_n dt), unclipped; on a step at either end of a contact (`tau`, from
    /// [`onset_fraction`]) with the onset correction's weighting.
    #[inline(always)]
    fn normal_with(&self, overlap: f64, d_n: f64, m_e: f64, damp: f64, tau: Option<f64>) -> f64 {
        match tau {
            // The contact began (or ends) within this step, τ dt from the force evaluation: the
            // evaluation stands for (½ + τ) dt of dashpot, and the spring's kink at the touch
            // misses k_n |v_n| dt (τ − ½)²/2 (BENCHMARKS.md, "Run time against error", finding
            // 5: the first-order restitution error at dt = 5e-6 s drops from 8e-4 to below 1e-6
            // with Gear-5, to ~1e-5 with velocity Verlet).
            Some(tau) => {
                let reach = d_n.abs();
                self.k_n * overlap + 0.5 * self.k_n * reach * (tau - 0.5) * (tau - 0.5)
                    - (0.5 + tau) * damp * m_e * d_n
            }
            None => self.k_n * overlap - damp * m_e * d_n,
        }
    }

    /// Forces of one contact.
    ///
    /// * `overlap` = a_i + a_j − |r| > 0, cm;
    /// * `v_n` = v·n̂ with v = d(R_i − R_j)/dt, cm/s (negative while approaching);
    /// * `slip` = ds/dt = (V_i − V_j)·ŝ + a_i ω_i + a_j ω_j, cm/s (ŝ = n̂ turned clockwise);
    /// * `m_e` = m_i m_j/(m_i + m_j) (m_i for a plate), g;
    /// * `shear` = δs accumulated since the contact began, cm; `dt` the step, s.
    ///
    /// The torque on i (and on j) is `a · f_s` (eq. tq with r_c = −a_i n̂, so r_c × ŝ = a_i).
    pub fn force(
        &self,
        overlap: f64,
        v_n: f64,
        slip: f64,
        m_e: f64,
        shear: f64,
        dt: f64,
    ) -> ContactForce {
        if self.onset_correction {
            self.force_as::<true>(overlap, v_n, slip, m_e, shear, dt)
        } else {
            self.force_as::<false>(overlap, v_n, slip, m_e, shear, dt)
        }
    }

    /// [`CundallStrack::force`] with the onset switch fixed at compile time (as
    /// [`CundallStrack::normal_force_as`]; `ONSET` must equal `self.onset_correction`).
    #[inline(always)]
    pub fn force_as<const ONSET: bool>(
        &self,
        overlap: f64,
        v_n: f64,
        slip: f64,
        m_e: f64,
        shear: f64,
        dt: f64,
    ) -> ContactForce {
        self.force_step::<ONSET>(overlap, v_n * dt, slip * dt, m_e, shear, self.gamma_n / dt)
    }

    /// The history and slip the step starts from, with the onset correction: where the dashpot
    /// turns F_n attractive before a separation, the Coulomb limit μ|F_n| passes through zero
    /// while the disks still touch, and the continuous law truncates δs to zero at that
    /// instant; the slip after it starts a new history. Sampled once a step, the zero is
    /// missed and δs keeps the last sampled limit, an error of order μ k_n v_n dt in the force
    /// that lasts to the separation: first order, and the largest error of a contact that
    /// sticks to its end (docs/physics.md §5.1). Near the zero F_n changes at −k_n v_n (the
    /// dashpot's change is m_e times the pair's own acceleration, F_n/m_e → 0 there), so F_n
    /// crossed zero within this step when F_n < 0 < F_n + k_n d_n (F_n = `raw`, dyn, without
    /// the onset weighting), a fraction −F_n/(k_n d_n) of the step before the evaluation: δs
    /// restarts from zero with that fraction of the slip `d_s`. Otherwise `(shear, d_s)`.
    #[inline(always)]
    fn after_zero(&self, raw: f64, d_n: f64, d_s: f64, shear: f64) -> (f64, f64) {
        let rise = self.k_n * d_n;
        if raw < 0.0 && raw + rise > 0.0 {
            (0.0, -raw / rise * d_s)
        } else {
            (shear, d_s)
        }
    }

    /// [`CundallStrack::force_as`] per step (as [`CundallStrack::normal_force_step`]): `d_n` =
    /// v_n dt and `d_s` = slip × dt (cm, this step's normal approach and slip), `damp` = γ_n/dt.
    /// With the onset correction a `shear` of +0 means the pair was apart at the last
    /// evaluation, and the history returned is never +0 (a zero history is −0).
    #[inline(always)]
    pub fn force_step<const ONSET: bool>(
        &self,
        overlap: f64,
        d_n: f64,
        d_s: f64,
        m_e: f64,
        shear: f64,
        damp: f64,
    ) -> ContactForce {
        if !ONSET {
            let f_n = self.normal_with(overlap, d_n, m_e, damp, None);
            let (cap, f_s, shear) = self.sheared(f_n, shear, d_s);
            return ContactForce {
                f_n,
                f_s,
                shear: self.truncated(shear, cap),
            };
        }
        // With the onset correction a history of +0 marks a pair that did not touch at the last
        // evaluation (the engine forgets δs as +0 when a pair is apart, and a touching contact
        // keeps −0 for a zero history, `marked`): an approaching contact's first step is known
        // from it, not guessed from δ < |v_n| dt, which misses a touch that fell on the last
        // evaluation (the approach's curvature then makes δ exceed |v_n| dt; docs/physics.md
        // §5.1).
        let first = shear.to_bits() == 0;
        let tau = onset_fraction(overlap, d_n, first);
        let f_n = self.normal_with(overlap, d_n, m_e, damp, tau);
        // F_n without the onset weighting (the same as f_n off the steps at either end).
        let raw = if tau.is_some() {
            self.normal_with(overlap, d_n, m_e, damp, None)
        } else {
            f_n
        };
        let (shear, d_s) = self.after_zero(raw, d_n, d_s, shear);
        let (cap, f_s, shear) = match tau {
            // The step at either end of a contact, τ of it in contact (docs/physics.md §5.1): a
            // contact that began τ dt before the evaluation has slipped for τ of the step, so
            // its history starts at τ d_s; one that ends τ dt after it stands for (½ + τ) dt of
            // a stuck spring's force, which drops to zero at the separation (a sliding contact's
            // μ|F_n| is weighted through the corrected F_n already; stuck or sliding is decided
            // on the uncorrected F_n). Inline: as a cold call the onset variant took 3.8 % more
            // instructions, as selects on every contact 2.2 % more.
            Some(tau) => {
                let cap = self.mu * f_n.abs();
                let touching = d_n < 0.0;
                let shear = if touching {
                    shear + tau * d_s
                } else {
                    shear + d_s
                };
                let spring = self.k_s * shear;
                let weight = if touching { 1.0 } else { 0.5 + tau };
                let f_s = if spring.abs() < self.mu * raw.abs() {
                    -weight * spring
                } else {
                    -clamp(spring, cap)
                };
                (cap, f_s, shear)
            }
            None => self.sheared(f_n, shear, d_s),
        };
        let shear = marked(self.truncated(shear, cap));
        ContactForce { f_n, f_s, shear }
    }

    /// Inside a contact: the Coulomb limit μ|F_n| (dyn), the shear force (dyn) and δs (cm, not
    /// yet truncated) after this step's slip `d_s`.
    #[inline(always)]
    fn sheared(&self, f_n: f64, shear: f64, d_s: f64) -> (f64, f64, f64) {
        let cap = self.mu * f_n.abs();
        // δs is the total shear displacement of the contact: add this step's slip.
        let shear = shear + d_s;
        // eq. (fs): F_s = −sign(δs) min(k_s|δs|, μ|F_n|), written as a clamp (no branches:
        // whether a contact sticks or slides is unpredictable, a mispredicted one costs more).
        (cap, -clamp(self.k_s * shear, cap), shear)
    }

    /// Sliding: the spring stretches no further than the Coulomb limit μ|F_n|/k_s
    /// (Cundall–Strack). Without truncation the divisor is 0, the limit ∞ (or NaN for cap = 0),
    /// which the clamp passes δs through unchanged: one path, no test per contact.
    #[inline(always)]
    fn truncated(&self, shear: f64, cap: f64) -> f64 {
        let divisor = if self.shear_truncation { self.k_s } else { 0.0 };
        clamp(shear, cap / divisor)
    }
}

/// A touching contact's history with the onset correction: never +0 (the mark of a pair apart),
/// a zero history kept as −0.
#[inline(always)]
fn marked(shear: f64) -> f64 {
    if shear == 0.0 {
        -0.0
    } else {
        shear
    }
}

/// With the onset correction, the fraction τ of this step that a contact at one of its ends
/// spends touching, or `None` inside a contact: an approaching contact on its `first` step
/// touched τ = δ/(|v_n| dt) of the step before the evaluation, at most the whole step (a touch
/// within the last step that the approach's curvature or acceleration makes look older); a
/// separating one with δ < |v_n| dt parts τ dt after it.
#[inline(always)]
fn onset_fraction(overlap: f64, d_n: f64, first: bool) -> Option<f64> {
    let reach = d_n.abs();
    if d_n < 0.0 {
        first.then(|| {
            if overlap < reach {
                overlap / reach
            } else {
                1.0
            }
        })
    } else if overlap < reach {
        Some(overlap / reach)
    } else {
        None
    }
}

/// The engine's view of the law ([`ContactLaw`]): each function is the inherent one of the same
/// name, or the expression the engine's loops and ledger used before they were generic over the
/// law (the same floating-point operations in the same order: the same bits).
impl ContactLaw for CundallStrack {
    #[inline(always)]
    fn onset_correction(&self) -> bool {
        self.onset_correction
    }

    /// μ > 0 and k_s > 0.
    #[inline(always)]
    fn has_friction(&self) -> bool {
        self.mu > 0.0 && self.k_s > 0.0
    }

    /// γ_n/dt, 1/s².
    #[inline(always)]
    fn damp(&self, dt: f64) -> f64 {
        self.gamma_n / dt
    }

    /// The linear law does not use the effective radius.
    #[inline(always)]
    fn normal_force_step<const ONSET: bool>(
        &self,
        overlap: f64,
        _r_e: f64,
        d_n: f64,
        m_e: f64,
        damp: f64,
    ) -> f64 {
        CundallStrack::normal_force_step::<ONSET>(self, overlap, d_n, m_e, damp)
    }

    #[inline(always)]
    fn force_step<const ONSET: bool>(
        &self,
        overlap: f64,
        _r_e: f64,
        d_n: f64,
        d_s: f64,
        m_e: f64,
        shear: f64,
        damp: f64,
    ) -> ContactForce {
        CundallStrack::force_step::<ONSET>(self, overlap, d_n, d_s, m_e, shear, damp)
    }

    #[inline]
    fn force(
        &self,
        overlap: f64,
        _r_e: f64,
        v_n: f64,
        slip: f64,
        m_e: f64,
        shear: f64,
        dt: f64,
    ) -> ContactForce {
        CundallStrack::force(self, overlap, v_n, slip, m_e, shear, dt)
    }

    /// ½ k_n δ².
    #[inline(always)]
    fn normal_energy(&self, overlap: f64, _r_e: f64) -> f64 {
        0.5 * self.k_n * overlap * overlap
    }

    /// ½ k_s δs² (whatever the overlap).
    #[inline(always)]
    fn shear_energy(&self, _overlap: f64, _r_e: f64, shear: f64) -> f64 {
        0.5 * self.k_s * shear * shear
    }

    /// ½ k_n δ² and ½ k_s (δs²): the shear part squares δs first (as the energy always has), which
    /// may differ from [`ContactLaw::shear_energy`] in the last bit.
    #[inline(always)]
    fn elastic_energy(&self, overlap: f64, _r_e: f64, shear: f64) -> (f64, f64) {
        (
            0.5 * self.k_n * overlap * overlap,
            0.5 * self.k_s * shear.powi(2),
        )
    }

    /// ½ k_s (δs_new² − δs_old²) taken off the shear force's work −F_s (ds/dt) dt; the dashpot's
    /// γ_n m_e v_n² dt.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn dissipation(
        &self,
        _overlap: f64,
        _r_e: f64,
        m_e: f64,
        v_n: f64,
        slip: f64,
        f_s: f64,
        shear_old: f64,
        shear_new: f64,
        dt: f64,
    ) -> (f64, f64) {
        let damping = self.gamma_n * m_e * v_n * v_n * dt;
        let friction =
            -f_s * slip * dt - 0.5 * self.k_s * (shear_new * shear_new - shear_old * shear_old);
        (damping, friction)
    }

    #[inline]
    fn collision(&self, m_e: f64) -> Option<Collision> {
        Some(Collision::of(self, m_e))
    }
}

/// The linear law takes the constants as they are.
impl FromConstants for CundallStrack {
    const UNITS: (&'static str, &'static str) = ("dyn/cm", "1/s");

    fn from_constants(c: &Constants) -> Result<Self, (&'static str, String)> {
        Ok(CundallStrack {
            k_n: c.k_n,
            k_s: c.k_s,
            gamma_n: c.gamma_n,
            mu: c.mu,
            shear_truncation: c.shear_truncation,
            onset_correction: c.onset_correction,
        })
    }
}

/// `x` limited to [−lim, lim] (lim ≥ 0) by two compare-selects, as x86's minsd/maxsd compute
/// them: the same value as `x.max(-lim).min(lim)` for every number, without the extra NaN
/// handling of `f64::max`/`min` (a NaN x stays NaN here; the health check then stops the run).
#[inline(always)]
pub(crate) fn clamp(x: f64, lim: f64) -> f64 {
    let x = if x < -lim { -lim } else { x };
    if x > lim {
        lim
    } else {
        x
    }
}

/// Linear spring–dashpot analytics (docs/physics.md §9.1, the linear spring–dashpot
/// collision): contact time and restitution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Collision {
    /// Undamped angular frequency √(k_n/m_e), 1/s.
    pub omega0: f64,
    /// Contact duration π/ω_d, s (infinite when overdamped).
    pub contact_time: f64,
    /// Normal coefficient of restitution exp(−γ_n t_c/2).
    pub restitution: f64,
}

impl Collision {
    /// Analytic head-on collision of effective mass `m_e` (g) under the law.
    pub fn of(law: &CundallStrack, m_e: f64) -> Collision {
        let omega0 = (law.k_n / m_e).sqrt();
        let wd2 = omega0 * omega0 - 0.25 * law.gamma_n * law.gamma_n;
        if wd2 <= 0.0 {
            return Collision {
                omega0,
                contact_time: f64::INFINITY,
                restitution: 0.0,
            };
        }
        let contact_time = std::f64::consts::PI / wd2.sqrt();
        Collision {
            omega0,
            contact_time,
            restitution: (-0.5 * law.gamma_n * contact_time).exp(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn law(trunc: bool) -> CundallStrack {
        CundallStrack {
            k_n: 1e5,
            k_s: 1e5,
            gamma_n: 200.0,
            mu: 0.2,
            shear_truncation: trunc,
            onset_correction: false,
        }
    }

    #[test]
    fn normal_force_is_spring_plus_dashpot() {
        let c = law(true).force(1e-3, -2.0, 0.0, 0.5, 0.0, 1e-6);
        assert!((c.f_n - (100.0 + 200.0 * 0.5 * 2.0)).abs() < 1e-9);
        assert_eq!(c.f_s, 0.0);
    }

    #[test]
    fn shear_opposes_slip_and_is_capped() {
        let l = law(true);
        // Small δs: elastic, F_s = −k_s δs.
        let c = l.force(1e-3, 0.0, 0.0, 1.0, 1e-5, 1e-6);
        assert!((c.f_s + 1.0).abs() < 1e-9);
        // Large δs: capped at μ|F_n| = 20 dyn and truncated to μ|F_n|/k_s.
        let c = l.force(1e-3, 0.0, 0.0, 1.0, -1e-2, 1e-6);
        assert!((c.f_s - 20.0).abs() < 1e-9);
        assert!((c.shear + 2e-4).abs() < 1e-15);
        // Without truncation the force is still capped but δs is kept.
        let c = law(false).force(1e-3, 0.0, 0.0, 1.0, -1e-2, 1e-6);
        assert!((c.f_s - 20.0).abs() < 1e-9);
        assert_eq!(c.shear, -1e-2);
    }

    #[test]
    fn clamp_equals_max_then_min_for_numbers() {
        let v = [
            -3.0,
            -1.0,
            -0.5,
            -0.0,
            0.0,
            0.25,
            1.0,
            7.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for &x in &v {
            for lim in [0.0, 0.5, 1.0, f64::INFINITY] {
                let want = x.max(-lim).min(lim);
                assert_eq!(clamp(x, lim), want, "clamp({x}, {lim})");
            }
        }
    }

    /// The law as the engine sees it ([`ContactLaw`]) gives the inherent functions' bits, and its
    /// springs' forces are the derivatives of its energies (central differences).
    #[test]
    fn the_engine_view_is_the_law() {
        let l = law(true);
        let c =
            ContactLaw::force_step::<false>(&l, 1e-3, 0.05, -2e-6, 1e-7, 0.5, 3e-6, l.damp(1e-6));
        let d = l.force_step::<false>(1e-3, -2e-6, 1e-7, 0.5, 3e-6, l.gamma_n / 1e-6);
        assert_eq!(c, d);
        assert!(l.has_friction() && !law(false).onset_correction());
        let h = 1e-7;
        for x in [1e-4, 1e-3, 5e-3] {
            let f_n = ContactLaw::normal_force_step::<false>(&l, x, 0.05, 0.0, 1.0, 0.0);
            let de = (l.normal_energy(x + h, 0.05) - l.normal_energy(x - h, 0.05)) / (2.0 * h);
            assert!((f_n - de).abs() < 1e-6 * f_n, "normal {x}: {f_n} vs {de}");
            let f_s = ContactLaw::force_step::<false>(&l, 1.0, 0.05, 0.0, 0.0, 1.0, x, 0.0).f_s;
            let de =
                (l.shear_energy(1.0, 0.05, x + h) - l.shear_energy(1.0, 0.05, x - h)) / (2.0 * h);
            assert!((f_s + de).abs() < 1e-6 * de, "shear {x}: {f_s} vs {de}");
        }
        let (n, s) = l.elastic_energy(1e-3, 0.05, 2e-4);
        assert_eq!(n, l.normal_energy(1e-3, 0.05));
        assert!((s - l.shear_energy(1e-3, 0.05, 2e-4)).abs() <= 1e-15 * s);
        // Sticking with no slip and no approach: nothing dissipated.
        assert_eq!(
            l.dissipation(1e-3, 0.05, 0.5, 0.0, 0.0, -1.0, 1e-5, 1e-5, 1e-6),
            (0.0, 0.0)
        );
    }

    #[test]
    fn paper_restitution_values() {
        // docs/physics.md §9.1: e = 0.961 (pp, m_e = m/2), e_w = 0.946 (wall, m_e = m), a = 0.1.
        let m = 0.1 * std::f64::consts::PI * 0.01;
        let pp = Collision::of(&law(true), m / 2.0);
        let pw = Collision::of(&law(true), m);
        assert!((pp.restitution - 0.961).abs() < 1e-3);
        assert!((pw.restitution - 0.946).abs() < 1e-3);
        assert!((pp.contact_time - 3.94e-4).abs() < 1e-6);
        assert!((pw.contact_time - 5.57e-4).abs() < 1e-6);
    }
}
