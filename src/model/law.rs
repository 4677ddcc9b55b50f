//! What the engine asks of a contact law ([`ContactLaw`]), in the spirit of HOOMD-blue's pair
//! evaluators: the law is a small value (its constants), the pair and plate loops are written
//! once and generic over it, and each law's force, elastic energy and dissipation are its own.
//! A law is one file in `src/model/` with its type and an `impl ContactLaw` (as
//! [`CundallStrack`](crate::model::contact::CundallStrack) in `contact.rs`).
//!
//! The caller reduces one contact's geometry to an overlap, an effective radius, this step's
//! normal approach and slip, an effective mass and the shear history carried from the previous
//! step (plates: R_e = a_i, m_e = m_i). CGS units: forces in dyn, lengths in cm, energies in
//! erg, times in s.
//!
//! The run layer holds a [`Law`](crate::model::laws::Law), the enum of the registered laws
//! (`src/model/laws.rs`); the engine resolves it once per force evaluation
//! ([`ContactLaw::visit`]) and runs its loops monomorphised for the law inside.

use crate::model::contact::Collision;

/// What a law returns for one contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactForce {
    /// Normal force on i along n̂ (positive = repulsive), dyn.
    pub f_n: f64,
    /// Shear force on i along ŝ, dyn.
    pub f_s: f64,
    /// Shear displacement to carry to the next step, cm.
    pub shear: f64,
}

/// A contact law the engine's loops are generic over: the per-step force of one contact, the
/// energy its springs hold and the energy it dissipates. The engine's hot loops call the
/// `*_step` functions with `#[inline(always)]` copies, so an implementation should mark them
/// `#[inline(always)]` too.
///
/// `ONSET` is the law's compile-time variant switch, resolved once per force evaluation
/// (the onset correction of Cundall–Strack): it must equal [`ContactLaw::onset_correction`]; a
/// law without the variant returns `false` there and ignores it.
pub trait ContactLaw: Copy + Send + Sync {
    /// True when the law has the onset variant switched on (the `ONSET` the loops pass).
    fn onset_correction(&self) -> bool;

    /// True when some contact can exert a shear force, and so a torque: otherwise the engine
    /// keeps no shear history and does not integrate the rotation.
    fn has_friction(&self) -> bool;

    /// The law's per-step constant for a step of `dt` (s), computed once per force evaluation
    /// and handed back as `damp` to [`ContactLaw::force_step`] and
    /// [`ContactLaw::normal_force_step`].
    fn damp(&self, dt: f64) -> f64;

    /// Normal force of one contact along n̂ (positive = repulsive), dyn, from the overlap (cm),
    /// this step's normal approach `d_n` = v_n dt (cm), the effective mass `m_e` (g) and `damp`
    /// ([`ContactLaw::damp`]): the frictionless loops' law.
    /// `r_e` is the effective radius a_i a_j/(a_i + a_j) (a_i for a plate), cm.
    fn normal_force_step<const ONSET: bool>(
        &self,
        overlap: f64,
        r_e: f64,
        d_n: f64,
        m_e: f64,
        damp: f64,
    ) -> f64;

    /// Forces of one contact and its new shear history, from the overlap (cm), this step's
    /// normal approach `d_n` = v_n dt and slip `d_s` = (ds/dt) dt (cm), the effective mass `m_e`
    /// (g), the history `shear` carried from the last step and `damp` ([`ContactLaw::damp`]);
    /// `r_e` the effective radius (cm). The engine forgets a pair's history as +0 when it finds
    /// the pair apart and keeps every other value as the law returned it, the sign of a zero
    /// included (an onset variant may mark a touching contact's zero history as −0).
    #[allow(clippy::too_many_arguments)]
    fn force_step<const ONSET: bool>(
        &self,
        overlap: f64,
        r_e: f64,
        d_n: f64,
        d_s: f64,
        m_e: f64,
        shear: f64,
        damp: f64,
    ) -> ContactForce;

    /// [`ContactLaw::force_step`] from rates: `v_n` = v·n̂ and `slip` = ds/dt (cm/s), the step
    /// `dt` (s), the variant taken from [`ContactLaw::onset_correction`] at run time (the plate
    /// law's form).
    #[allow(clippy::too_many_arguments)]
    fn force(
        &self,
        overlap: f64,
        r_e: f64,
        v_n: f64,
        slip: f64,
        m_e: f64,
        shear: f64,
        dt: f64,
    ) -> ContactForce;

    /// Elastic energy of the normal spring at `overlap` with effective radius `r_e` (cm), erg.
    fn normal_energy(&self, overlap: f64, r_e: f64) -> f64;

    /// Elastic energy held by the shear history `shear` at `overlap`, effective radius `r_e`
    /// (cm), erg: what is dissipated when the contact opens and the history is forgotten (the
    /// engine then passes the overlap 0).
    fn shear_energy(&self, overlap: f64, r_e: f64, shear: f64) -> f64;

    /// Elastic energy of a contact between two particles at `overlap` with the history `shear`
    /// (cm), erg, as (normal spring, shear spring): the terms the engine's `Simulation::energy`
    /// adds, in that order. By default [`ContactLaw::normal_energy`] and
    /// [`ContactLaw::shear_energy`].
    fn elastic_energy(&self, overlap: f64, r_e: f64, shear: f64) -> (f64, f64) {
        (
            self.normal_energy(overlap, r_e),
            self.shear_energy(overlap, r_e, shear),
        )
    }

    /// Energy dissipated by one contact in one step of `dt` (s), erg, as (normal damping,
    /// friction): from the overlap and effective radius (cm), the effective mass `m_e` (g), the
    /// normal rate `v_n` and slip rate `slip` (cm/s), the shear force `f_s` (dyn) and the history before (`shear_old`) and after
    /// (`shear_new`) the step (cm). Friction is the work of the shear force on the slip minus
    /// the change of the energy the history holds.
    #[allow(clippy::too_many_arguments)]
    fn dissipation(
        &self,
        overlap: f64,
        r_e: f64,
        m_e: f64,
        v_n: f64,
        slip: f64,
        f_s: f64,
        shear_old: f64,
        shear_new: f64,
        dt: f64,
    ) -> (f64, f64);

    /// The analytic head-on collision of effective mass `m_e` (g), when the law has one that
    /// does not depend on the impact speed.
    fn collision(&self, _m_e: f64) -> Option<Collision> {
        None
    }

    /// The head-on collision of effective mass `m_e` (g) and radius `r_e` (cm) at the impact
    /// speed `v` (cm/s): contact time and restitution (the linear law's do not depend on v or
    /// r_e: [`ContactLaw::collision`]).
    fn impact(&self, m_e: f64, _r_e: f64, _v: f64) -> Collision {
        self.collision(m_e)
            .expect("a law without a speed-independent collision implements `impact`")
    }

    /// The time the stability limits are in units of ([`ContactLaw::impact`] at the speed `v`,
    /// cm/s), s: the contact time of a linear spring as stiff as the law's stiffest moment of
    /// that collision. For the linear law its own contact time (π/ω₀ when overdamped).
    fn stability_time(&self, m_e: f64, r_e: f64, v: f64) -> f64 {
        let c = self.impact(m_e, r_e, v);
        if c.contact_time.is_finite() {
            c.contact_time
        } else {
            std::f64::consts::PI / c.omega0
        }
    }

    /// Whether `other` is the same law (possibly with other constants): what a simulation's
    /// plates may run beside it. Always true for a concrete law type.
    fn same_law(&self, _other: &Self) -> bool {
        true
    }

    /// Call `v` with the concrete law and `wall`, the same law with the plates' constants
    /// (`[contact.wall]`): the laws themselves, or for the enum of registered laws
    /// ([`Law`](crate::model::laws::Law)) the ones it holds. The engine calls it once per force
    /// evaluation, so that its loops run monomorphised for the concrete law.
    #[inline(always)]
    fn visit<V: LawVisitor>(&self, wall: &Self, v: V) -> V::Output {
        v.visit(self, wall)
    }
}

/// Work to be done with a concrete law ([`ContactLaw::visit`]): a generic closure.
pub trait LawVisitor {
    /// What the work returns.
    type Output;
    /// Do the work with `law` between particles and `wall` between particles and plates.
    fn visit<M: ContactLaw>(self, law: &M, wall: &M) -> Self::Output;
}
