//! Accuracy and stability of the time integration against the time step, for both integrators
//! ([`Integrator::Gear5`], the paper's, and [`Integrator::VelocityVerlet`]).
//!
//! * [`restitution`]: error of the restitution coefficient of one head-on collision (two equal
//!   disks, or a disk and a fixed plate; g = 0) against the linear spring–dashpot's closed form
//!   (docs/physics.md §9.1, §16.1), worst and mean over the phase at which the contact starts
//!   within a step;
//! * [`energy_drift`]: energy error per collision of a few elastic, frictionless disks bouncing
//!   under gravity (γ_n = 0, μ = 0: the energy is conserved exactly, §16.2);
//! * [`stability_limit`]: the largest step, in units of the contact time, at which repeated
//!   collisions stay bounded;
//! * [`largest_dt_for_tolerance`]: the largest step at which the restitution error stays below a
//!   tolerance (`grainbox check --tolerance`);
//! * [`restitution_1d`]: a local one-dimensional copy of the collision loop, to try a treatment of
//!   the contact onset ([`Onset::PartialStep`]) without changing the engine;
//! * [`block_estimate`], [`loglog_slope`]: the statistics the benchmark (`cargo bench --bench
//!   accuracy`) needs.
//!
//! All collision functions step the engine on tiny scenes ([`Experiment`]), except
//! [`restitution_1d`]. CGS units throughout: cm, g, s, dyn, erg.

use crate::model::contact::{Collision, CundallStrack};
use crate::model::integrate::Gear;
use crate::model::integrate::Integrator;
use crate::run::experiment::{Body, Experiment, Setup, FAR};

/// Normal impact speed of the test collisions, cm/s. The law is linear, so the restitution does
/// not depend on it (up to round-off); 5 cm/s is typical of the vibrated bed.
pub const IMPACT_SPEED: f64 = 5.0;

/// Free-flight steps before the first contact: the contact starts `LEAD_STEPS + phase` steps
/// after t = 0.
const LEAD_STEPS: f64 = 40.0;

/// Steps after the contact has ended before the outgoing velocity is read: the Gear history needs
/// a few steps to relax to free flight (physics tests: 200 is ample).
const AFTER_STEPS: usize = 200;

/// Default number of onset phases: (k + ½)/20, k = 0..19.
pub const DEFAULT_PHASES: usize = 20;

/// A disk: radius (cm) and areal density (g/cm²); mass m = ρπa².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disk {
    /// Radius a, cm.
    pub radius: f64,
    /// Areal density ρ, g/cm².
    pub density: f64,
}

impl Disk {
    /// Mass ρπa², g.
    pub fn mass(&self) -> f64 {
        self.density * std::f64::consts::PI * self.radius * self.radius
    }

    /// The disk of radius `radius` (cm) that has mass `mass` (g).
    pub fn with_mass(radius: f64, mass: f64) -> Disk {
        Disk {
            radius,
            density: mass / (std::f64::consts::PI * radius * radius),
        }
    }
}

/// What the disk collides with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Partner {
    /// An equal disk coming the other way: m_e = m/2.
    Disk,
    /// A fixed plate: m_e = m.
    Plate,
}

impl Partner {
    /// Effective mass of the collision of a disk of mass `m` (g) with this partner, g.
    pub fn effective_mass(self, m: f64) -> f64 {
        match self {
            Partner::Disk => 0.5 * m,
            Partner::Plate => m,
        }
    }

    /// "pp" or "wall".
    pub fn label(self) -> &'static str {
        match self {
            Partner::Disk => "pp",
            Partner::Plate => "wall",
        }
    }
}

/// Restitution coefficient measured over several contact-onset phases, against the analytic one.
#[derive(Debug, Clone, PartialEq)]
pub struct RestitutionError {
    /// Analytic e = exp(−γ_n t_c/2) (docs/physics.md §9.1).
    pub analytic: f64,
    /// Analytic contact time π/ω_d, s.
    pub contact_time: f64,
    /// Measured e for each onset phase (k + ½)/n, in order (NaN where the collision broke down).
    pub measured: Vec<f64>,
    /// max |e − e_analytic| over the phases (NaN if any collision broke down).
    pub worst: f64,
    /// mean |e − e_analytic| over the phases.
    pub mean: f64,
    /// mean (e − e_analytic): the part of the error that survives averaging over the onset phase.
    pub bias: f64,
}

impl RestitutionError {
    fn from_measured(truth: Collision, measured: Vec<f64>) -> RestitutionError {
        let n = measured.len() as f64;
        let err: Vec<f64> = measured.iter().map(|e| e - truth.restitution).collect();
        let broken = err.iter().any(|d| !d.is_finite());
        RestitutionError {
            analytic: truth.restitution,
            contact_time: truth.contact_time,
            worst: if broken {
                f64::NAN
            } else {
                err.iter().fold(0.0, |m, d| m.max(d.abs()))
            },
            mean: err.iter().map(|d| d.abs()).sum::<f64>() / n,
            bias: err.iter().sum::<f64>() / n,
            measured,
        }
    }

    /// True when every collision completed with a finite result.
    pub fn ok(&self) -> bool {
        self.worst.is_finite()
    }
}

/// The onset phase of collision `k` of `n`: the contact starts (k + ½)/n of a step after a force
/// evaluation (phase 0 is avoided: there round-off decides which step sees the contact).
pub fn onset_phase(k: usize, n: usize) -> f64 {
    (k as f64 + 0.5) / n as f64
}

/// Step `sim` through one contact (overlap from `overlap`, cm) and [`AFTER_STEPS`] beyond; false
/// if the engine flagged trouble, a value became non-finite or the contact did not end within
/// `budget` steps.
fn through_contact(
    sim: &mut Experiment,
    overlap: impl Fn(&Experiment) -> f64,
    budget: u64,
) -> bool {
    let (mut started, mut after) = (false, None);
    while after.is_none_or(|n| n < AFTER_STEPS) {
        sim.step();
        let d = overlap(sim);
        if sim.failed() || !d.is_finite() || sim.steps() > budget {
            return false;
        }
        if d > 0.0 {
            started = true;
        } else if started {
            after = Some(after.map_or(0, |n| n + 1));
        }
    }
    true
}

/// Step budget of one test collision: the lead, 20 contact times, the tail.
fn budget(t_c: f64, dt: f64) -> u64 {
    (LEAD_STEPS + 2.0 + 20.0 * t_c / dt) as u64 + AFTER_STEPS as u64 + 100
}

/// The box of the test collisions: `disk`'s density, 10 cm wide, no gravity, the top plate far
/// away (the bottom plate is the partner of the plate collisions).
fn collision_setup(disk: Disk, dt: f64, integrator: Integrator) -> Setup {
    Setup {
        density: disk.density,
        width: 10.0,
        plate_gap: FAR,
        gravity: 0.0,
        dt,
        integrator,
    }
}

/// Measured restitution of one head-on collision of `disk` with `partner` (g = 0, no friction
/// effect: the impact is normal and the disks do not spin) at step `dt` (s), contact starting
/// `phase` ∈ (0, 1) of a step after a force evaluation. `None` if the engine broke down.
pub fn collision_restitution(
    law: &CundallStrack,
    disk: Disk,
    partner: Partner,
    dt: f64,
    integrator: Integrator,
    phase: f64,
) -> Option<f64> {
    let (a, v0) = (disk.radius, IMPACT_SPEED);
    let truth = Collision::of(law, partner.effective_mass(disk.mass()));
    let budget = budget(truth.contact_time.min(1.0), dt);
    let setup = collision_setup(disk, dt, integrator);
    let body = |x, y, vx, vy| Body::moving(x, y, a, vx, vy);
    match partner {
        Partner::Disk => {
            // Approach at ±v0 along x: relative speed 2 v0.
            let gap = 2.0 * v0 * (LEAD_STEPS + phase) * dt;
            let xs = [5.0 - a - 0.5 * gap, 5.0 + a + 0.5 * gap];
            let bodies = [body(xs[0], 50.0, v0, 0.0), body(xs[1], 50.0, -v0, 0.0)];
            let mut sim = Experiment::new(*law, &bodies, setup);
            let overlap = |s: &Experiment| 2.0 * a - (s.x(1) - s.x(0));
            if !through_contact(&mut sim, overlap, budget) {
                return None;
            }
            let e = (sim.velocity(1).0 - sim.velocity(0).0) / (2.0 * v0);
            e.is_finite().then_some(e)
        }
        Partner::Plate => {
            let gap = v0 * (LEAD_STEPS + phase) * dt;
            let mut sim = Experiment::new(*law, &[body(5.0, a + gap, 0.0, -v0)], setup);
            let overlap = |s: &Experiment| a - s.y(0);
            if !through_contact(&mut sim, overlap, budget) {
                return None;
            }
            let e = sim.velocity(0).1 / v0;
            e.is_finite().then_some(e)
        }
    }
}

/// Restitution error of a head-on collision of `disk` with `partner` at step `dt` (s) with
/// `integrator`, over `onset_phases` contact-onset phases (k + ½)/n: worst and mean
/// |e − e_analytic| and the mean signed error. The analytic e uses m_e = m/2 (two equal disks) or
/// m_e = m (plate); g = 0 (docs/physics.md §9.1, §16.1).
pub fn restitution(
    law: &CundallStrack,
    disk: Disk,
    partner: Partner,
    dt: f64,
    integrator: Integrator,
    onset_phases: usize,
) -> RestitutionError {
    let truth = Collision::of(law, partner.effective_mass(disk.mass()));
    let measured = (0..onset_phases)
        .map(|k| {
            collision_restitution(
                law,
                disk,
                partner,
                dt,
                integrator,
                onset_phase(k, onset_phases),
            )
            .unwrap_or(f64::NAN)
        })
        .collect();
    RestitutionError::from_measured(truth, measured)
}

/// Number of touch positions [`stick_slip_error`] takes the worst over.
pub const STICK_SLIP_SHIFTS: usize = 8;

/// The spins after an oblique collision of `disk` (not spinning) with `partner`, rad/s (one per
/// disk), starting `shift` contact times of travel from the touch; `None` if it broke down.
///
/// * Plate: the disk comes in at 45° (v = (V, −V), V = [`IMPACT_SPEED`]). Its contact point
///   slips at V; friction stops the slip within the contact when μ ≳ (1 + e)⁻¹/3 ≈ 0.17, after
///   which the stuck spring springs back: stick–slip.
/// * Disk: it moves at V along x towards an equal disk at rest whose centre is a (half the
///   contact distance) off its line: the contact's slip slows, stops and reverses.
fn oblique_spins(
    law: &CundallStrack,
    disk: Disk,
    partner: Partner,
    dt: f64,
    integrator: Integrator,
    shift: f64,
) -> Option<Vec<f64>> {
    let (a, v) = (disk.radius, IMPACT_SPEED);
    let t_c = Collision::of(law, partner.effective_mass(disk.mass()))
        .contact_time
        .min(1.0);
    let setup = collision_setup(disk, dt, integrator);
    let lead = v * t_c * (0.25 + shift);
    let budget = (2.0 * t_c * (1.25 + shift) / dt) as u64 + 40 * AFTER_STEPS as u64;
    let (mut sim, n) = match partner {
        Partner::Plate => {
            let y = a + lead;
            let b = [Body::moving(5.0, y, a, v, -v)];
            (Experiment::new(*law, &b, setup), 1)
        }
        Partner::Disk => {
            // Touch when the centres are 2a apart: |dx| = √3 a with the offset a.
            let x0 = 5.0 - 3f64.sqrt() * a - lead;
            let b = [
                Body::moving(x0, 50.0, a, v, 0.0),
                Body::moving(5.0, 50.0 + a, a, 0.0, 0.0),
            ];
            (Experiment::new(*law, &b, setup), 2)
        }
    };
    let overlap = |s: &Experiment| match partner {
        Partner::Plate => a - s.y(0),
        Partner::Disk => {
            let (dx, dy) = (s.dx(0, 1), s.y(0) - s.y(1));
            2.0 * a - (dx * dx + dy * dy).sqrt()
        }
    };
    if !through_contact(&mut sim, overlap, budget) {
        return None;
    }
    let spins: Vec<f64> = (0..n).map(|i| sim.spin(i)).collect();
    spins.iter().all(|w| w.is_finite()).then_some(spins)
}

/// The dt → 0 spins of the collisions of [`stick_slip_error`] at each of the
/// [`STICK_SLIP_SHIFTS`] touch positions:
/// velocity Verlet with the onset correction at t_c/4000 (its error there is ~10⁻⁵ of the
/// tangential impulse, tests/timestep.rs).
pub fn stick_slip_reference(law: &CundallStrack, disk: Disk, partner: Partner) -> Vec<Vec<f64>> {
    let t_c = Collision::of(law, partner.effective_mass(disk.mass())).contact_time;
    let reference = CundallStrack {
        onset_correction: true,
        ..*law
    };
    (0..STICK_SLIP_SHIFTS)
        .map(|k| {
            oblique_spins(
                &reference,
                disk,
                partner,
                t_c / 4000.0,
                Integrator::VelocityVerlet,
                stick_slip_shift(k),
            )
            .unwrap_or_default()
        })
        .collect()
}

/// The k-th touch position, in contact times of travel: spread over 0.3 t_c by an irrational
/// stride, so that the touch falls at unrelated phases of any step.
fn stick_slip_shift(k: usize) -> f64 {
    0.3 * (k as f64 * 0.618_033_988_749_894_9).fract()
}

/// Relative error of the tangential impulse of an oblique stick–slip collision at step `dt` (s)
/// with `integrator` — a disk at 45° on the plate, or a disk hitting an equal one at rest at
/// impact parameter a (the disks not spinning at first; no gravity): the worst over the
/// [`STICK_SLIP_SHIFTS`] touch positions of max_i |ω_i − ω_i,ref| / max_i |ω_i,ref| (each disk's
/// spin change is a I/a times the tangential impulse it received). `reference` from
/// [`stick_slip_reference`]; NaN when a collision broke down.
pub fn stick_slip_error(
    law: &CundallStrack,
    disk: Disk,
    partner: Partner,
    dt: f64,
    integrator: Integrator,
    reference: &[Vec<f64>],
) -> f64 {
    let mut worst = 0.0f64;
    for (k, r) in reference.iter().enumerate() {
        let Some(w) = oblique_spins(law, disk, partner, dt, integrator, stick_slip_shift(k)) else {
            return f64::NAN;
        };
        let scale = r.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        if w.len() != r.len() || scale == 0.0 {
            return f64::NAN;
        }
        let err = w
            .iter()
            .zip(r)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        worst = worst.max(err / scale);
    }
    worst
}

/// First-order model of the restitution error from the dashpot's jumps, worst and mean |Δe|
/// over the onset phases (k + ½)/n, k < `onset_phases`, of [`restitution`], for a collision of
/// effective mass `m_e` (g) at step `dt` (s).
///
/// The unclipped dashpot jumps from 0 to +γ_n m_e v_in when a contact starts and from
/// −γ_n m_e v_out to 0 when it ends. Both integrators sum the force samples times dt (the
/// velocity picks up F(t_k) dt from every step), so each jump leaves an impulse error
/// F (½ − τ) dt, τ dt being the time between the jump and the nearest sample inside the contact.
/// The onset error is a velocity perturbation at the start, which the contact's half oscillation
/// returns as −e times itself at the end; the separation error adds directly. With t_c/dt = n + f
/// (n whole, 0 ≤ f < 1) the two are tied, τ_on + τ_off = 1 + f if τ_on ≥ f, else f, and
/// Δe = −e γ_n dt (1 − τ_on − τ_off): +e γ_n dt f for a fraction 1 − f of the onset phases,
/// −e γ_n dt (1 − f) for the rest. Over a continuum of phases: worst |Δe| = e γ_n dt max(f, 1 − f)
/// (as f → 0 or 1 the phases with the larger error become rare; at a whole t_c/dt the two errors
/// cancel for every phase), mean |Δe| = 2 e γ_n dt f(1 − f), mean Δe = 0: first order in dt, with
/// a coefficient that saws with the fractional part f of t_c/dt. Not included: the spring
/// force's kink at the touch, a second-order term ~ω₀²dt²/8 in Δe (ω₀²dt/(8γ_n) relative to this
/// one: 0.2 for a pair at the paper's dt, growing ∝ dt); and within ~0.02 of a whole t_c/dt
/// which of the sampled phases fall in the rare case depends on the numerical contact duration,
/// which differs from t_c by a small fraction of a step. Returns (worst, mean).
pub fn onset_error_model(
    law: &CundallStrack,
    m_e: f64,
    dt: f64,
    onset_phases: usize,
) -> (f64, f64) {
    let c = Collision::of(law, m_e);
    let f = (c.contact_time / dt).fract();
    let scale = c.restitution * law.gamma_n * dt;
    // Onset phase p: the touch comes p of a step after a sample, so τ_on = 1 − p.
    let errors: Vec<f64> = (0..onset_phases)
        .map(|k| {
            let tau_on = 1.0 - onset_phase(k, onset_phases);
            if tau_on >= f {
                scale * f
            } else {
                scale * (1.0 - f)
            }
        })
        .collect();
    let worst = errors.iter().fold(0.0f64, |m, &e| m.max(e));
    (
        worst,
        errors.iter().sum::<f64>() / onset_phases.max(1) as f64,
    )
}

/// How the contact onset is treated in the local collision loop [`restitution_1d`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Onset {
    /// As in the engine: F_n = k_n δ − γ_n m_e v_n from the first step with δ > 0.
    Engine,
    /// At the step on which a contact begins (or the last one before it ends), the dashpot is
    /// scaled by s = ½ + τ ∈ (½, 3/2], τ = δ/(|v_n| dt): τ dt is the time since the touch (or
    /// until the separation), and (½ + τ) dt the part of the interval this force evaluation
    /// stands for (the velocity update integrates a force by the midpoint rule over
    /// [t − dt/2, t + dt/2]) that the contact occupies, including the part of the previous
    /// (next) interval, whose force evaluation missed the contact. Recognised without state as
    /// δ < |v_n| dt; elsewhere s = 1, so the law is unchanged except on one step at each end of
    /// a contact, and the change vanishes as dt → 0. This removes the first-order error.
    PartialStepDashpot,
    /// [`Onset::PartialStepDashpot`], and on the same steps the spring force gets the impulse the
    /// midpoint rule misses on the kink of k_n δ(t) at the touch, + k_n |v_n| dt (τ − ½)²/2 (the
    /// leading second-order error).
    PartialStep,
}

/// Normal force of the 1D collision loop, dyn: overlap `overlap` (cm), normal velocity `v_n`
/// (cm/s), effective mass `m_e` (g). The law's own normal force, with its onset correction off
/// ([`Onset::Engine`]) or on ([`Onset::PartialStep`]); [`Onset::PartialStepDashpot`] is the
/// law's correction without its spring term.
fn force_1d(law: &CundallStrack, onset: Onset, overlap: f64, v_n: f64, m_e: f64, dt: f64) -> f64 {
    if overlap <= 0.0 {
        return 0.0;
    }
    let with = |onset_correction| CundallStrack {
        onset_correction,
        ..*law
    };
    match onset {
        Onset::Engine => with(false).normal_force(overlap, v_n, m_e, dt),
        Onset::PartialStep => with(true).normal_force(overlap, v_n, m_e, dt),
        Onset::PartialStepDashpot => {
            let f = with(true).normal_force(overlap, v_n, m_e, dt);
            let reach = (v_n * dt).abs();
            if overlap >= reach {
                return f;
            }
            let tau = overlap / reach;
            f - 0.5 * law.k_n * reach * (tau - 0.5) * (tau - 0.5)
        }
    }
}

/// One collision of the local 1D loop: the gap q (cm) between a body of mass `m_e` (g) and a wall,
/// closing at [`IMPACT_SPEED`], overlap δ = −q, integrated exactly as the engine integrates a
/// coordinate. Equivalent to the engine's plate collision (m_e = m) and, since both integrators
/// are linear, to the relative motion of an equal pair (m_e = m/2). `None` if it broke down.
pub fn collision_restitution_1d(
    law: &CundallStrack,
    m_e: f64,
    dt: f64,
    integrator: Integrator,
    phase: f64,
    onset: Onset,
) -> Option<f64> {
    let v0 = IMPACT_SPEED;
    let truth = Collision::of(law, m_e);
    let budget = budget(truth.contact_time.min(1.0), dt);
    let mut q = Gear::zeros(1);
    q.set(0, v0 * (LEAD_STEPS + phase) * dt, -v0, 0.0, dt);
    let inv_m = [1.0 / m_e];
    let h = 0.5 * dt * dt;
    let (mut started, mut after, mut steps) = (false, 0, 0u64);
    while after < AFTER_STEPS {
        match integrator {
            Integrator::Gear5 => {
                q.predict();
                let f = force_1d(law, onset, -q.r[0][0], q.r[1][0] / dt, m_e, dt);
                q.correct(&[f], &inv_m, dt);
            }
            Integrator::VelocityVerlet => {
                q.r[1][0] += q.r[2][0];
                q.r[0][0] += q.r[1][0];
                let f = force_1d(law, onset, -q.r[0][0], q.r[1][0] / dt, m_e, dt);
                q.r[2][0] = f * inv_m[0] * h;
                q.r[1][0] += q.r[2][0];
            }
        }
        steps += 1;
        let d = -q.r[0][0];
        if !d.is_finite() || steps > budget {
            return None;
        }
        if d > 0.0 {
            started = true;
        } else if started {
            after += 1;
        }
    }
    let e = q.rate(0, dt) / v0;
    e.is_finite().then_some(e)
}

/// [`restitution`] with the local 1D loop [`collision_restitution_1d`] and an onset treatment:
/// effective mass `m_e` (g), step `dt` (s).
pub fn restitution_1d(
    law: &CundallStrack,
    m_e: f64,
    dt: f64,
    integrator: Integrator,
    onset_phases: usize,
    onset: Onset,
) -> RestitutionError {
    let truth = Collision::of(law, m_e);
    let measured = (0..onset_phases)
        .map(|k| {
            collision_restitution_1d(
                law,
                m_e,
                dt,
                integrator,
                onset_phase(k, onset_phases),
                onset,
            )
            .unwrap_or(f64::NAN)
        })
        .collect();
    RestitutionError::from_measured(truth, measured)
}

/// Energy error of elastic collisions, relative to the initial total energy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyDrift {
    /// Collisions (disk–disk and disk–plate contacts begun) in the run.
    pub collisions: usize,
    /// Σ |E after − E before| over the collision-free intervals / E0 / collisions: the mean
    /// energy error one collision leaves behind (dimensionless).
    pub per_collision: f64,
    /// (E_end − E0)/E0 / collisions: the net drift per collision (signed).
    pub net_per_collision: f64,
    /// max |E(t) − E0|/E0 over every step, also in mid-contact.
    pub max_deviation: f64,
    /// Initial total energy E0 (kinetic + gravitational from y = 0 + elastic), erg.
    pub e0: f64,
}

impl EnergyDrift {
    /// True when the run stayed finite.
    pub fn ok(&self) -> bool {
        self.per_collision.is_finite() && self.max_deviation.is_finite()
    }
}

/// Physical time of the [`energy_drift`] run, s.
pub const ENERGY_RUN_TIME: f64 = 0.4;

/// Energy error per collision of four elastic, frictionless disks (radii 0.09–0.11 cm, areal
/// density 0.1 g/cm², k_n = 10⁵ dyn/cm, γ_n = 0, μ = 0) bouncing on the fixed bottom plate and on
/// each other under g = 981 cm/s² in a periodic box 0.6 cm wide, for [`ENERGY_RUN_TIME`] s at
/// step `dt` (s). With γ_n = 0 and μ = 0 the forces derive from a potential, so the total energy
/// is conserved exactly (docs/physics.md §16.2); what is left is the integrator's error. The
/// same scene as the physics test `energy_conserved_without_damping`.
pub fn energy_drift(dt: f64, integrator: Integrator) -> EnergyDrift {
    let law = CundallStrack {
        k_n: 1e5,
        k_s: 1e5,
        gamma_n: 0.0,
        mu: 0.0,
        shear_truncation: true,
        onset_correction: false,
    };
    let g = 981.0;
    let radii = [0.1, 0.09, 0.11, 0.1];
    let xs = [0.1, 0.3, 0.45, 0.2];
    let ys = [0.3, 0.6, 0.9, 1.2];
    let vx = [15.0, -10.0, 5.0, -12.0];
    let bodies: Vec<Body> = (0..4)
        .map(|i| Body {
            x: xs[i],
            y: ys[i],
            radius: radii[i],
            v: [vx[i], 0.0],
            omega: 0.0,
            ay: -g,
        })
        .collect();
    let setup = Setup {
        density: 0.1,
        width: 0.6,
        plate_gap: FAR,
        gravity: g,
        dt,
        integrator,
    };
    let mut sim = Experiment::new(law, &bodies, setup);
    let e0 = sim.energy();
    let n = sim.len();
    let mut touching = vec![false; n * (n - 1) / 2 + n];
    let (mut collisions, mut pending, mut free_steps) = (0usize, 0usize, 0usize);
    let (mut e_ref, mut abs_jumps, mut max_dev) = (e0, 0.0, 0.0f64);
    // The Gear history relaxes to free flight within ~5 steps after a contact ends.
    let settle = 20;
    let steps = (ENERGY_RUN_TIME / dt).round() as u64;
    let mut ov = Vec::with_capacity(touching.len());
    for _ in 0..steps {
        sim.step();
        let e = sim.energy();
        if !e.is_finite() || sim.failed() {
            return EnergyDrift {
                collisions,
                per_collision: f64::NAN,
                net_per_collision: f64::NAN,
                max_deviation: f64::NAN,
                e0,
            };
        }
        max_dev = max_dev.max((e - e0).abs());
        sim.overlaps(&mut ov);
        let mut any = false;
        for (t, &o) in touching.iter_mut().zip(&ov) {
            if o > 0.0 && !*t {
                pending += 1;
            }
            *t = o > 0.0;
            any |= *t;
        }
        free_steps = if any { 0 } else { free_steps + 1 };
        if free_steps == settle && pending > 0 {
            abs_jumps += (e - e_ref).abs();
            e_ref = e;
            collisions += pending;
            pending = 0;
        }
    }
    let c = collisions.max(1) as f64;
    EnergyDrift {
        collisions,
        per_collision: abs_jumps / e0 / c,
        net_per_collision: (e_ref - e0) / e0 / c,
        max_deviation: max_dev / e0,
        e0,
    }
}

/// Collisions of one repeated-collision run in [`repeated_collision_bounded`].
pub const REPEATS: usize = 12;

/// Largest restitution accepted per collision by [`repeated_collision_bounded`]: 1 + this.
pub const RESTITUTION_SLACK: f64 = 1e-2;

/// Whether [`REPEATS`] successive head-on collisions at step `dt` (s) stay bounded: g = 0, a disk
/// of mass `m` (g) bouncing between two fixed plates ([`Partner::Plate`], m_e = m) or two disks of
/// mass `m` bouncing off each other around a periodic box ([`Partner::Disk`], m_e = m/2), starting
/// at [`IMPACT_SPEED`] (relative speed 2·[`IMPACT_SPEED`] for the pair). Bounded means: no
/// trouble flagged by the engine (non-finite values, an overlap beyond half a radius), every
/// contact ends, every collision's restitution (outgoing / incoming normal speed) is at most
/// 1 + [`RESTITUTION_SLACK`], and the final speed is not above the initial one (no runaway).
/// Three different first onset phases are tried; all must pass.
pub fn repeated_collision_bounded(
    law: &CundallStrack,
    m: f64,
    partner: Partner,
    dt: f64,
    integrator: Integrator,
) -> bool {
    [0.13, 0.47, 0.81]
        .iter()
        .all(|&phase| repeated_run(law, m, partner, dt, integrator, phase))
}

/// A repeated-collision scene: the simulation, its normal speed (cm/s), its overlap (cm) and the
/// free-flight steps between two collisions at the start speed.
type RepeatedScene = (
    Experiment,
    fn(&Experiment) -> f64,
    Box<dyn Fn(&Experiment) -> f64>,
    f64,
);

fn repeated_run(
    law: &CundallStrack,
    m: f64,
    partner: Partner,
    dt: f64,
    integrator: Integrator,
    phase: f64,
) -> bool {
    let a = 0.1;
    let disk = Disk::with_mass(a, m);
    let v0 = IMPACT_SPEED;
    let t_c = Collision::of(law, partner.effective_mass(m))
        .contact_time
        .min(1.0);
    let setup = |width: f64, plate_gap: f64| Setup {
        density: disk.density,
        width,
        plate_gap,
        gravity: 0.0,
        dt,
        integrator,
    };
    let body = |x, y, vx, vy| Body::moving(x, y, a, vx, vy);
    // (simulation, normal speed, overlap, flight steps at the start speed)
    let (mut sim, speed, overlap, flight): RepeatedScene = match partner {
        Partner::Plate => {
            // Bottom plate at 0, top plate at H; LEAD_STEPS of flight at v0 to each plate.
            let gap = v0 * LEAD_STEPS * dt;
            let h = 2.0 * a + 2.0 * gap;
            let y0 = a + v0 * (LEAD_STEPS + phase) * dt;
            let sim = Experiment::new(*law, &[body(0.5, y0, 0.0, -v0)], setup(1.0, h));
            (
                sim,
                |s| s.velocity(0).1.abs(),
                Box::new(move |s: &Experiment| {
                    let y = s.y(0);
                    (a - y).max(a - (h - y))
                }),
                2.0 * LEAD_STEPS,
            )
        }
        Partner::Disk => {
            // Relative flight of 2 LEAD_STEPS steps at 2 v0 between the two meeting points.
            let gap = 2.0 * v0 * LEAD_STEPS * dt;
            let w = (4.0 * a + 2.0 * gap).max(0.5);
            let g0 = 2.0 * v0 * (LEAD_STEPS + phase) * dt;
            let xs = [0.5 * w - a - 0.5 * g0, 0.5 * w + a + 0.5 * g0];
            let bodies = [body(xs[0], 0.5, v0, 0.0), body(xs[1], 0.5, -v0, 0.0)];
            let sim = Experiment::new(*law, &bodies, setup(w, FAR));
            (
                sim,
                |s| (s.velocity(1).0 - s.velocity(0).0).abs(),
                Box::new(move |s: &Experiment| 2.0 * a - s.dx(1, 0).abs()),
                (w - 4.0 * a) / (2.0 * v0 * dt),
            )
        }
    };
    let v_start = speed(&sim);
    // Generous: the flights lengthen as the speed decays (e^REPEATS ≥ 0.28 for e ≥ 0.9).
    let budget = (REPEATS as f64 * (4.0 * flight + 20.0 * t_c / dt)) as u64 + 1000;
    let (mut in_contact, mut collisions) = (false, 0usize);
    let mut v_free = v_start;
    let mut v_before: Option<f64> = None;
    while collisions <= REPEATS {
        sim.step();
        let d = overlap(&sim);
        let v = speed(&sim);
        if sim.failed() || !d.is_finite() || !v.is_finite() || sim.steps() > budget {
            return false;
        }
        if d > 0.0 && !in_contact {
            // A contact begins: v_free is the incoming speed of this one and the outgoing speed of
            // the previous one.
            if let Some(vb) = v_before {
                if v_free > (1.0 + RESTITUTION_SLACK) * vb {
                    return false;
                }
            }
            v_before = Some(v_free);
            collisions += 1;
        }
        in_contact = d > 0.0;
        if !in_contact {
            v_free = v;
        }
    }
    v_free <= v_start * (1.0 + RESTITUTION_SLACK)
}

/// A stability limit: the largest stable step and the contact time it is measured in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StabilityLimit {
    /// Largest dt at which the test holds (bisection), s (0 if it fails already at t_c/100,
    /// infinite if it holds up to 100 t_c).
    pub dt_max: f64,
    /// Analytic contact time π/ω_d of the collision, s.
    pub contact_time: f64,
}

impl StabilityLimit {
    /// dt_max / t_c.
    pub fn ratio(&self) -> f64 {
        self.dt_max / self.contact_time
    }
}

/// Scan dt upwards from t_c/100 by factors of 1.1 up to the first step where `ok` fails, then
/// bisect (relative precision 10⁻⁴) between the last passing and the first failing one.
fn largest_passing(t_c: f64, ok: impl Fn(f64) -> bool) -> StabilityLimit {
    let mut lo = t_c / 100.0;
    let done = |dt_max| StabilityLimit {
        dt_max,
        contact_time: t_c,
    };
    if !ok(lo) {
        return done(0.0);
    }
    let mut hi = lo * 1.1;
    while ok(hi) {
        lo = hi;
        hi *= 1.1;
        if hi > 100.0 * t_c {
            return done(f64::INFINITY);
        }
    }
    while hi / lo - 1.0 > 1e-4 {
        let mid = (lo * hi).sqrt();
        if ok(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    done(lo)
}

/// The largest step (s) at which repeated collisions stay bounded
/// ([`repeated_collision_bounded`]), for a disk of mass `m` (g) against `partner` under `law`
/// with `integrator`; in units of the collision's contact time t_c via [`StabilityLimit::ratio`].
/// Scanned upwards from t_c/100 by factors of 1.1 to the first unbounded step, then bisected
/// (relative precision 10⁻⁴) between the last bounded and the first unbounded one.
pub fn stability_limit(
    integrator: Integrator,
    law: &CundallStrack,
    m: f64,
    partner: Partner,
) -> StabilityLimit {
    let t_c = Collision::of(law, partner.effective_mass(m)).contact_time;
    largest_passing(t_c, |dt| {
        repeated_collision_bounded(law, m, partner, dt, integrator)
    })
}

/// Whether a lasting contact stays bounded at step `dt` (s): a body of mass m_e (g) =
/// `partner.effective_mass(m)` resting on the fixed plate under g = 981 cm/s² (overlap
/// m_e g/k_n), set oscillating about it at 2 % of that amplitude (so it does not leave the plate
/// even where the integrator inflates the amplitude, as Verlet does by 1/√(1 − (ω₀dt/2)²)), is
/// stepped for 200 contact times (at least 2000 steps). Bounded: the engine flags no trouble and
/// the largest excursion |δ − δ_eq| over the last third of the run is at most twice the largest
/// over the first third (a stable step keeps a bounded or decaying envelope, whose sampled
/// maximum varies by less than that away from ω dt = π resonances; an unstable one grows
/// geometrically). This is the linear stability of the
/// spring–dashpot oscillator, what a dense bed's enduring contacts need; for [`Partner::Disk`] it
/// is the oscillator of the relative motion of an equal pair.
pub fn resting_contact_bounded(
    law: &CundallStrack,
    m: f64,
    partner: Partner,
    dt: f64,
    integrator: Integrator,
) -> bool {
    let (a, g) = (0.1, 981.0);
    let m_e = partner.effective_mass(m);
    let truth = Collision::of(law, m_e);
    let d_eq = m_e * g / law.k_n;
    let v = 0.02 * d_eq * truth.omega0;
    let disk = Disk::with_mass(a, m_e);
    let body = Body::moving(0.5, a - d_eq, a, 0.0, v);
    let setup = Setup {
        density: disk.density,
        width: 1.0,
        plate_gap: FAR,
        gravity: g,
        dt,
        integrator,
    };
    let mut sim = Experiment::new(*law, &[body], setup);
    let excursion = |s: &Experiment| (a - s.y(0) - d_eq).abs();
    let t_c = if truth.contact_time.is_finite() {
        truth.contact_time
    } else {
        1.0 / truth.omega0
    };
    let steps = ((200.0 * t_c / dt) as u64).max(2000);
    let (mut early, mut late) = (0.0f64, 0.0f64);
    for n in 0..steps {
        sim.step();
        let e = excursion(&sim);
        if sim.failed() || !e.is_finite() {
            return false;
        }
        if n < steps / 3 {
            early = early.max(e);
        } else if n >= steps - steps / 3 {
            late = late.max(e);
        }
    }
    late <= 2.0 * early
}

/// The largest step (s) at which a lasting contact stays bounded ([`resting_contact_bounded`]),
/// found as in [`stability_limit`]; t_c is the contact time of `partner`'s collision.
pub fn resting_contact_limit(
    integrator: Integrator,
    law: &CundallStrack,
    m: f64,
    partner: Partner,
) -> StabilityLimit {
    let t_c = Collision::of(law, partner.effective_mass(m)).contact_time;
    largest_passing(t_c, |dt| {
        resting_contact_bounded(law, m, partner, dt, integrator)
    })
}

/// The largest step (s) at which the worst restitution error over `onset_phases` onset phases,
/// [`restitution`]`.worst`, stays below `tol`, for `disk` against `partner` with `integrator`.
/// [`largest_on_the_way_up`] from t_c/4000, at most 10 t_c; `None` when even t_c/4000 misses
/// the tolerance (or breaks down).
pub fn largest_dt_for_tolerance(
    law: &CundallStrack,
    disk: Disk,
    partner: Partner,
    integrator: Integrator,
    tol: f64,
    onset_phases: usize,
) -> Option<f64> {
    let t_c = Collision::of(law, partner.effective_mass(disk.mass())).contact_time;
    if !t_c.is_finite() {
        return None;
    }
    let ok = |dt: f64| {
        let r = restitution(law, disk, partner, dt, integrator, onset_phases);
        r.worst < tol // NaN (broken) fails
    };
    largest_on_the_way_up(t_c / 4000.0, 10.0 * t_c, ok)
}

/// The largest step (s) at which `ok` holds, "on the way up": scanned from `start` by factors of
/// 1.25 to the first step that fails, then bisected (relative precision 10⁻³), so that a larger
/// step where a phase-dependent error happens to pass again does not count. `None` when `start`
/// already fails; at most `cap` (s).
pub fn largest_on_the_way_up(start: f64, cap: f64, ok: impl Fn(f64) -> bool) -> Option<f64> {
    let mut lo = start;
    if !ok(lo) {
        return None;
    }
    let mut hi = lo * 1.25;
    while ok(hi) {
        lo = hi;
        hi *= 1.25;
        if lo >= cap {
            return Some(cap);
        }
    }
    while hi / lo - 1.0 > 1e-3 {
        let mid = (lo * hi).sqrt();
        if ok(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(lo.min(cap))
}

/// A statistical estimate with its standard error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The estimate from all data.
    pub value: f64,
    /// Its standard error (block jackknife).
    pub stderr: f64,
}

/// What [`block_estimate`] estimates from a series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Statistic {
    /// ⟨q⟩.
    Mean,
    /// δq = √(⟨q²⟩ − ⟨q⟩²).
    Fluctuation,
}

/// `stat` of the series `x` with a block-jackknife standard error: `x` is cut into `blocks`
/// contiguous blocks of equal length (a remainder at the end is dropped), the statistic is
/// recomputed leaving out one block at a time (θ₋ᵦ), and SE² = (B−1)/B Σᵦ (θ₋ᵦ − θ̄)². Blocks
/// longer than the correlation time make the blocks independent; for the mean this is the standard
/// error of the block means. Needs `blocks ≥ 2` and at least one sample per block.
pub fn block_estimate(x: &[f64], blocks: usize, stat: Statistic) -> Estimate {
    assert!(blocks >= 2, "need at least two blocks");
    let len = x.len() / blocks;
    assert!(len >= 1, "fewer samples than blocks");
    let x = &x[..len * blocks];
    // Shift by the overall mean first: the fluctuation from raw sums of squares would lose digits.
    let shift = x.iter().sum::<f64>() / x.len() as f64;
    let sums: Vec<(f64, f64)> = x
        .chunks(len)
        .map(|c| {
            (
                c.iter().map(|v| v - shift).sum(),
                c.iter().map(|v| (v - shift).powi(2)).sum(),
            )
        })
        .collect();
    let theta = |s1: f64, s2: f64, n: f64| match stat {
        Statistic::Mean => shift + s1 / n,
        Statistic::Fluctuation => (s2 / n - (s1 / n).powi(2)).max(0.0).sqrt(),
    };
    let (t1, t2) = sums.iter().fold((0.0, 0.0), |(a, b), s| (a + s.0, b + s.1));
    let n = (len * blocks) as f64;
    let value = theta(t1, t2, n);
    let loo: Vec<f64> = sums
        .iter()
        .map(|s| theta(t1 - s.0, t2 - s.1, n - len as f64))
        .collect();
    let b = blocks as f64;
    let mean = loo.iter().sum::<f64>() / b;
    let var = (b - 1.0) / b * loo.iter().map(|t| (t - mean).powi(2)).sum::<f64>();
    Estimate {
        value,
        stderr: var.sqrt(),
    }
}

/// Least-squares slope of log y against log x: the order p of y ∝ x^p. Points with a
/// non-positive or non-finite coordinate are skipped; NaN with fewer than two points.
pub fn loglog_slope(x: &[f64], y: &[f64]) -> f64 {
    let pts: Vec<(f64, f64)> = x
        .iter()
        .zip(y)
        .filter(|(a, b)| **a > 0.0 && **b > 0.0 && a.is_finite() && b.is_finite())
        .map(|(a, b)| (a.ln(), b.ln()))
        .collect();
    if pts.len() < 2 {
        return f64::NAN;
    }
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    sxy / sxx
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Independent check of the limits against the engine: a lasting contact of two smallest
    /// disks of quick.toml (`accuracy::resting_contact_bounded`, the test behind BENCHMARKS.md's
    /// "Stability limits" table) stays bounded at 0.9 of the accepted step and grows at 1.1 of
    /// it, for both integrators.
    #[test]
    fn dt_limit_matches_the_engine() {
        use crate::scene::config::{Origin, Scene};
        use crate::scene::preflight::DtLimit;
        let s = Scene::from_toml(
            include_str!("../../configs/quick.toml"),
            Origin::File("quick.toml".into()),
            &[],
        )
        .unwrap();
        let law = s.contact;
        let a = s.particles.radius.smallest();
        let m = s.particles.density * std::f64::consts::PI * a * a;
        for integ in [Integrator::Gear5, Integrator::VelocityVerlet] {
            let lim = DtLimit::of(
                s.particles.density,
                &s.particles.radius,
                &s.law,
                &s.wall_law,
                integ,
                s.impact_speed(),
            );
            assert!(
                resting_contact_bounded(&law, m, Partner::Disk, 0.9 * lim.dt_max, integ),
                "{integ:?} unstable below the limit"
            );
            assert!(
                !resting_contact_bounded(&law, m, Partner::Disk, 1.1 * lim.dt_max, integ),
                "{integ:?} still stable above the limit: the refusal would be too strict"
            );
        }
    }

    fn paper_law() -> CundallStrack {
        CundallStrack {
            k_n: 1e5,
            k_s: 1e5,
            gamma_n: 200.0,
            mu: 0.2,
            shear_truncation: true,
            onset_correction: false,
        }
    }

    const MEAN_DISK: Disk = Disk {
        radius: 0.1,
        density: 0.1,
    };

    #[test]
    fn disk_and_partner_masses() {
        let d = Disk::with_mass(0.1, 2e-3);
        assert!((d.mass() - 2e-3).abs() < 1e-18);
        assert!((MEAN_DISK.mass() - 0.1 * std::f64::consts::PI * 0.01).abs() < 1e-18);
        assert_eq!(Partner::Disk.effective_mass(2.0), 1.0);
        assert_eq!(Partner::Plate.effective_mass(2.0), 2.0);
    }

    /// Truth: docs/physics.md §9.1/§16.1 — at the paper's dt = 5e-6 the restitution of both
    /// collisions is within 2e-3 of exp(−γ_n t_c/2) for both integrators, and the worst error
    /// over the onset phases shrinks when dt is divided by 4 (the error is first order in dt).
    #[test]
    fn restitution_matches_analytic_and_converges() {
        for integrator in [Integrator::Gear5, Integrator::VelocityVerlet] {
            for partner in [Partner::Disk, Partner::Plate] {
                let r = restitution(&paper_law(), MEAN_DISK, partner, 5e-6, integrator, 8);
                let r4 = restitution(&paper_law(), MEAN_DISK, partner, 1.25e-6, integrator, 8);
                let e = if partner == Partner::Disk {
                    0.961
                } else {
                    0.946
                };
                assert!((r.analytic - e).abs() < 1e-3, "{r:?}");
                assert!(
                    r.ok() && r.worst < 2e-3,
                    "{integrator:?} {partner:?}: {r:?}"
                );
                assert!(r.mean <= r.worst);
                assert!(
                    r4.worst < 0.5 * r.worst,
                    "{integrator:?} {partner:?}: {r:?} {r4:?}"
                );
            }
        }
    }

    /// Truth: the local 1D loop integrates the same equation with the same arithmetic as the
    /// engine (wall: the disk's height; pair: the relative coordinate of two equal disks, exact
    /// because both integrators are linear), so without treatment it reproduces the engine's e.
    #[test]
    fn local_loop_reproduces_the_engine() {
        let m = MEAN_DISK.mass();
        for integrator in [Integrator::Gear5, Integrator::VelocityVerlet] {
            for partner in [Partner::Disk, Partner::Plate] {
                for dt in [5e-6, 2e-5] {
                    let engine = restitution(&paper_law(), MEAN_DISK, partner, dt, integrator, 5);
                    let local = restitution_1d(
                        &paper_law(),
                        partner.effective_mass(m),
                        dt,
                        integrator,
                        5,
                        Onset::Engine,
                    );
                    for (a, b) in engine.measured.iter().zip(&local.measured) {
                        assert!(
                            (a - b).abs() < 1e-9,
                            "{integrator:?} {partner:?} {dt}: {a} {b}"
                        );
                    }
                }
            }
        }
    }

    /// The partial-step onset treatment changes only the steps at the ends of a contact: it
    /// converges to the same analytic e, and at the paper's dt it cuts the worst error of both
    /// integrators by more than 10× (Gear: to < 1e-5).
    #[test]
    fn partial_step_onset_removes_the_onset_error() {
        let m = MEAN_DISK.mass();
        for integrator in [Integrator::Gear5, Integrator::VelocityVerlet] {
            for m_e in [m / 2.0, m] {
                let law = paper_law();
                let fine = restitution_1d(&law, m_e, 1.25e-6, integrator, 8, Onset::PartialStep);
                assert!(fine.worst < 2e-5, "{integrator:?}: {fine:?}");
                let plain = restitution_1d(&law, m_e, 5e-6, integrator, 20, Onset::Engine);
                let treated = restitution_1d(&law, m_e, 5e-6, integrator, 20, Onset::PartialStep);
                assert!(
                    treated.worst < 0.1 * plain.worst,
                    "{integrator:?}: {plain:?} {treated:?}"
                );
                if integrator == Integrator::Gear5 {
                    assert!(treated.worst < 1e-5, "{treated:?}");
                }
            }
        }
    }

    /// The first-order model explains the engine's restitution error: at t_c/dt = n + f the
    /// worst and mean over 40 onset phases match it within 0.15 γ_n dt, for both integrators and
    /// several f. (dt = t_c/316 keeps the spring's second-order kink term, ~ω₀²dt²/8 = 0.2 γ_n dt
    /// at the paper's dt, small. Within ~0.02 of a whole t_c/dt, which phases fall in the rare
    /// case is decided by the numerical contact duration, not t_c: not tested there.)
    #[test]
    fn onset_model_explains_the_error() {
        let law = paper_law();
        let m_e = MEAN_DISK.mass() / 2.0;
        let t_c = Collision::of(&law, m_e).contact_time;
        for integrator in [Integrator::Gear5, Integrator::VelocityVerlet] {
            for n in [316.125, 316.25, 316.5, 316.75, 316.9] {
                let dt = t_c / n;
                let r = restitution_1d(&law, m_e, dt, integrator, 40, Onset::Engine);
                let (worst, mean) = onset_error_model(&law, m_e, dt, 40);
                let g = law.gamma_n * dt;
                assert!((r.worst - worst).abs() < 0.15 * g, "{n}: {r:?} vs {worst}");
                assert!((r.mean - mean).abs() < 0.15 * g, "{n}: {r:?} vs {mean}");
                assert!(r.bias.abs() < 0.05 * g, "{n}: {r:?}");
            }
        }
    }

    /// Truth (docs/physics.md §16.2): with γ_n = 0, μ = 0 the energy is conserved; the error per
    /// collision is below 1e-3 at the paper's dt and shrinks with dt.
    #[test]
    fn elastic_energy_error_small_and_shrinking() {
        for integrator in [Integrator::Gear5, Integrator::VelocityVerlet] {
            let a = energy_drift(1e-5, integrator);
            let b = energy_drift(5e-6, integrator);
            assert!(a.collisions >= 50, "{a:?}");
            assert!(b.ok() && b.per_collision < 1e-3, "{integrator:?}: {b:?}");
            assert!(
                b.per_collision < a.per_collision,
                "{integrator:?}: {a:?} {b:?}"
            );
        }
    }

    /// Truth: velocity Verlet is stable for the undamped oscillator while ω₀ dt < 2, i.e.
    /// dt < (2/π) t_c = 0.6366 t_c (t_c = π/ω₀ without damping): the resting-contact test must
    /// find that bound. Repeated collisions fail earlier, where the onset error makes e > 1; Gear
    /// must pass both at the paper's dt (t_c/79 for a pair) and fail at 2 t_c.
    #[test]
    fn stability_limits_are_plausible() {
        let m = MEAN_DISK.mass();
        let elastic = CundallStrack {
            gamma_n: 0.0,
            ..paper_law()
        };
        let v = resting_contact_limit(Integrator::VelocityVerlet, &elastic, m, Partner::Plate);
        assert!(
            (v.ratio() - 2.0 / std::f64::consts::PI).abs() < 2e-3,
            "{v:?}"
        );
        for integrator in [Integrator::Gear5, Integrator::VelocityVerlet] {
            let c = stability_limit(integrator, &paper_law(), m, Partner::Disk);
            assert!(c.dt_max > 5e-6 && c.ratio() < 1.0, "{integrator:?}: {c:?}");
            assert!(repeated_collision_bounded(
                &paper_law(),
                m,
                Partner::Plate,
                5e-6,
                integrator
            ));
            assert!(!repeated_collision_bounded(
                &paper_law(),
                m,
                Partner::Plate,
                2.0 * c.contact_time,
                integrator
            ));
        }
    }

    /// The returned step meets the tolerance, and just above it (within the bisection's 10⁻³)
    /// the worst error is at the tolerance: the error's sawtooth in dt (each time a contact spans
    /// one step fewer for some onset phase) may dip below it again further up.
    #[test]
    fn tolerance_dt_is_consistent() {
        let tol = 1e-3;
        for partner in [Partner::Disk, Partner::Plate] {
            let dt = largest_dt_for_tolerance(
                &paper_law(),
                MEAN_DISK,
                partner,
                Integrator::Gear5,
                tol,
                DEFAULT_PHASES,
            )
            .expect("reachable");
            let worst = |dt: f64| {
                restitution(
                    &paper_law(),
                    MEAN_DISK,
                    partner,
                    dt,
                    Integrator::Gear5,
                    DEFAULT_PHASES,
                )
                .worst
            };
            assert!(worst(dt) < tol, "{partner:?}: {dt}");
            assert!(worst(dt / 2.0) < tol, "{partner:?}: {dt}");
            assert!(worst(dt * 1.001) > 0.9 * tol, "{partner:?}: {dt}");
        }
    }

    #[test]
    fn block_estimate_of_the_mean_is_the_se_of_block_means() {
        let x: Vec<f64> = (0..40).map(|i| ((i * 7919) % 13) as f64 - 6.0).collect();
        let est = block_estimate(&x, 8, Statistic::Mean);
        let means: Vec<f64> = x.chunks(5).map(|c| c.iter().sum::<f64>() / 5.0).collect();
        let m = means.iter().sum::<f64>() / 8.0;
        let sd = (means.iter().map(|v| (v - m).powi(2)).sum::<f64>() / 7.0).sqrt();
        assert!((est.value - x.iter().sum::<f64>() / 40.0).abs() < 1e-12);
        assert!(
            (est.stderr - sd / 8f64.sqrt()).abs() < 1e-12,
            "{est:?} vs {}",
            sd / 8f64.sqrt()
        );
    }

    /// Truth: for independent Gaussian samples of σ = 1 the fluctuation estimates σ with a
    /// standard error ≈ 1/√(2N).
    #[test]
    fn block_estimate_of_the_fluctuation() {
        let mut rng = crate::model::rng::Rng::new(3);
        let x: Vec<f64> = (0..20_000).map(|_| 5.0 + rng.normal()).collect();
        let est = block_estimate(&x, 20, Statistic::Fluctuation);
        let (_, sd) = crate::run::observe::mean_std(&x);
        assert!((est.value - sd).abs() < 1e-12);
        let expected = 1.0 / (2.0 * 20_000f64).sqrt();
        assert!((est.value - 1.0).abs() < 4.0 * expected, "{est:?}");
        assert!(
            est.stderr > 0.5 * expected && est.stderr < 2.0 * expected,
            "{est:?} vs {expected}"
        );
    }

    #[test]
    fn loglog_slope_recovers_powers() {
        let x = [1.0, 2.0, 4.0, 8.0];
        let y: Vec<f64> = x.iter().map(|v: &f64| 3.0 * v.powi(2)).collect();
        assert!((loglog_slope(&x, &y) - 2.0).abs() < 1e-12);
        assert!(loglog_slope(&[1.0], &[1.0]).is_nan());
        assert!((loglog_slope(&[1.0, 2.0, 0.0], &[1.0, 2.0, 5.0]) - 1.0).abs() < 1e-12);
    }
}
