//! What the layers above may read and set of a [`Simulation`].
//!
//! The state is private to the engine: the Verlet table, the per-pair arrays and the particle
//! arrays change only inside the engine's builds, and from outside only through
//! [`Simulation::edit_particles`] (which rebuilds the tables) or [`Simulation::restore`] (which
//! checks them once). That is what lets the pair loops index the table unchecked without
//! re-validating it at every force evaluation.

use super::energy::Ledger;
use super::health::{well_formed_table, Trouble};
use super::neighbor::Neighbors;
use super::profile::Profile;
use super::step::Simulation;
use crate::model::integrate::Integrator;
use crate::model::law::ContactLaw;
use crate::model::state::Particles;
use crate::model::wall::Plates;

/// The engine's state as a checkpoint stores it: everything that a continued run needs to go on
/// bit for bit, beyond what the scene gives.
#[derive(Debug, Clone, PartialEq)]
pub struct Saved {
    /// Particle state (all Gear orders, forces of the last step).
    pub particles: Particles,
    /// Verlet table, plate candidates and contact histories as of the last build. `start`, `nbr`
    /// and the per-pair arrays are checked against the particle count by
    /// [`Simulation::restore`].
    pub table: SavedTable,
    /// Effective mass of each listed pair, g (the table's order).
    pub pair_me: Vec<f64>,
    /// Simulation time at which the drive started, s (`None`: plates at rest).
    pub drive_start: Option<f64>,
    /// Simulation time, s.
    pub time: f64,
    /// Steps taken.
    pub steps: u64,
    /// Vertical force of the bottom plate of the last step, dyn.
    pub bottom_force: f64,
    /// Vertical force of the top plate of the last step, dyn.
    pub top_force: f64,
    /// Σ bottom_force · dt since the start, dyn·s.
    pub bottom_impulse: f64,
    /// Largest overlap ratio of the last force evaluation and its particle.
    pub worst_overlap: (f64, usize),
    /// Energy bookkeeping, erg, if it was on.
    pub ledger: Option<Ledger>,
}

/// The parts of [`Neighbors`] a checkpoint stores (see its fields for units).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SavedTable {
    /// Skin thickness, cm.
    pub skin: f64,
    /// Row starts (n + 1 of them).
    pub start: Vec<u32>,
    /// Partner indices.
    pub nbr: Vec<u32>,
    /// δs of each listed pair, cm.
    pub shear: Vec<f64>,
    /// Positions at the last build, cm.
    pub x_ref: Vec<f64>,
    /// See `x_ref`.
    pub y_ref: Vec<f64>,
    /// Bottom plate candidates.
    pub bottom: Vec<u32>,
    /// Top plate candidates.
    pub top: Vec<u32>,
    /// δs against the bottom plate, cm.
    pub bottom_shear: Vec<f64>,
    /// δs against the top plate, cm.
    pub top_shear: Vec<f64>,
    /// Sidewall candidates at x = 0 (empty without sidewalls).
    pub left: Vec<u32>,
    /// Sidewall candidates at x = W.
    pub right: Vec<u32>,
    /// δs against the wall at x = 0, cm (empty without sidewalls).
    pub left_shear: Vec<f64>,
    /// δs against the wall at x = W, cm (empty without sidewalls).
    pub right_shear: Vec<f64>,
    /// Builds so far.
    pub builds: u64,
}

impl<L: ContactLaw> Simulation<L> {
    /// Particle state (positions, Gear orders, radii, masses, forces of the last evaluation).
    pub fn particles(&self) -> &Particles {
        &self.p
    }

    /// Change the particles' state by hand (set positions, velocities, spins), then rebuild the
    /// tables from the new positions (x wrapped into [0, W), the particles keep their numbers,
    /// the contact history of pairs still listed is kept). Panics if `edit` changes the number
    /// of particles or the length of one of their arrays.
    pub fn edit_particles<R>(&mut self, edit: impl FnOnce(&mut Particles) -> R) -> R {
        let n = self.p.len();
        let r = edit(&mut self.p);
        assert!(
            self.p.is_consistent(n),
            "edit_particles must keep {n} particles in every array"
        );
        self.wrap_x();
        self.build_table();
        r
    }

    /// Plate motion.
    pub fn plates(&self) -> &Plates {
        &self.plates
    }

    /// Whether the box has sidewalls (x not periodic).
    pub fn sidewalls(&self) -> bool {
        self.plates.sidewalls.on()
    }

    /// The contact law.
    pub fn law(&self) -> &L {
        &self.law
    }

    /// The law between particles and plates: the particles' law with the plates' constants
    /// (`[contact.wall]`; the particles' own unless [`Simulation::set_wall`] changed them).
    pub fn wall(&self) -> &L {
        &self.wall
    }

    /// Use `wall` between particles and plates. It must be the same law as the particles' (a
    /// [`Law`](crate::model::laws::Law) of the same variant), with its own constants.
    pub fn set_wall(&mut self, wall: L) {
        assert!(
            self.law.same_law(&wall),
            "the plates' law must be the particles' law (with its own constants)"
        );
        self.wall = wall;
    }

    /// Verlet table, plate candidates and contact history (read only; the engine builds them).
    pub fn neighbors(&self) -> &Neighbors {
        &self.nb
    }

    /// The shear displacement δs of each listed pair, in the table's order ([`Neighbors::nbr`]),
    /// cm, to set a contact's history by hand.
    pub fn pair_shear_mut(&mut self) -> &mut [f64] {
        &mut self.nb.shear
    }

    /// Effective mass m_i m_j/(m_i + m_j) of each listed pair, in the table's order, g.
    pub fn pair_masses(&self) -> &[f64] {
        &self.pair_me
    }

    /// Periodic width W, cm.
    pub fn width(&self) -> f64 {
        self.width
    }

    /// Gravity g (acting in −y), cm/s².
    pub fn gravity(&self) -> f64 {
        self.gravity
    }

    /// Time step, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Simulation time, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Vertical force of the bottom plate on the particles in the last step, dyn.
    pub fn bottom_force(&self) -> f64 {
        self.bottom_force
    }

    /// Vertical force of the top plate on the particles in the last step, dyn (≤ 0).
    pub fn top_force(&self) -> f64 {
        self.top_force
    }

    /// Σ over steps of the bottom plate's force · dt since the start, dyn·s.
    pub fn bottom_impulse(&self) -> f64 {
        self.bottom_impulse
    }

    /// Time integrator.
    pub fn integrator(&self) -> Integrator {
        self.integrator
    }

    /// Choose the time integrator (before the first step: the Gear orders of a running state
    /// mean different things to the two integrators).
    pub fn set_integrator(&mut self, integrator: Integrator) {
        self.integrator = integrator;
    }

    /// Every how many Verlet builds the particles are renumbered spatially (0 = never).
    pub fn sort_every(&self) -> u64 {
        self.sort_every
    }

    /// Renumber the particles spatially every this many Verlet builds (0 = never). Particle
    /// indices then change during the run: code that follows one particle must leave it at 0.
    pub fn set_sort_every(&mut self, builds: u64) {
        self.sort_every = builds;
    }

    /// Largest overlap accepted, as a fraction of the smaller radius, before a step is flagged.
    pub fn max_overlap(&self) -> f64 {
        self.max_overlap
    }

    /// See [`Simulation::max_overlap`].
    pub fn set_max_overlap(&mut self, ratio: f64) {
        self.max_overlap = ratio;
    }

    /// Kinetic energy per unit mass (cm²/s²) above which the run counts as blowing up; checked
    /// every 1024 steps (∞: never).
    pub fn set_max_specific_ke(&mut self, limit: f64) {
        self.max_specific_ke = limit;
    }

    /// From this many particles on, a step runs on all rayon threads (the same result; default
    /// [`super::step::PARALLEL_MIN`]). Step from a thread of the pool (`ThreadPool::install`):
    /// from any other thread each parallel loop waits for the pool's threads to wake.
    pub fn set_parallel_min(&mut self, n: usize) {
        self.parallel_min = n;
    }

    /// From this many particles the pair loop visits the pairs that touched at the last build
    /// first, in the parallel loop's plan (default [`super::step::TOUCHING_FIRST_FROM`]). The
    /// order of summation follows this choice, not the thread count: results are bit-identical
    /// for any number of threads either way, not between the two orders. Not kept in
    /// checkpoints.
    pub fn set_touching_first_from(&mut self, n: usize) {
        self.touching_first_from = n;
    }

    /// Energy bookkeeping (plate work, dissipation), erg, when switched on.
    pub fn ledger(&self) -> Option<&Ledger> {
        self.ledger.as_ref()
    }

    /// Switch the energy bookkeeping on, from zero (it keeps the pair loop on one thread).
    pub fn keep_ledger(&mut self) {
        self.ledger = Some(Ledger::default());
    }

    /// Where step time goes, when profiling is on.
    pub fn profile(&self) -> Option<&Profile> {
        self.profile.as_ref()
    }

    /// Switch profiling of the step's sections on (`grainbox run --profile`); batches of steps
    /// then take plain steps.
    pub fn keep_profile(&mut self) {
        self.profile = Some(Profile::default());
    }

    /// Largest overlap / smaller radius of the last force evaluation, and — when that exceeds
    /// [`Simulation::max_overlap`] — a particle of the contact, else 0.
    pub fn worst_overlap(&self) -> (f64, usize) {
        self.worst_overlap
    }

    /// The first problem found, if any; the simulation keeps stepping, the caller decides.
    pub fn trouble(&self) -> Option<Trouble> {
        self.trouble
    }

    /// The engine's state for a checkpoint.
    pub fn saved(&self) -> Saved {
        let nb = &self.nb;
        Saved {
            particles: self.p.clone(),
            table: SavedTable {
                skin: nb.skin,
                start: nb.start.clone(),
                nbr: nb.nbr.clone(),
                shear: nb.shear.clone(),
                x_ref: nb.x_ref.clone(),
                y_ref: nb.y_ref.clone(),
                bottom: nb.bottom.clone(),
                top: nb.top.clone(),
                bottom_shear: nb.bottom_shear.clone(),
                top_shear: nb.top_shear.clone(),
                left: nb.left.clone(),
                right: nb.right.clone(),
                left_shear: nb.left_shear.clone(),
                right_shear: nb.right_shear.clone(),
                builds: nb.builds,
            },
            pair_me: self.pair_me.clone(),
            drive_start: self.plates.drive_start,
            time: self.time,
            steps: self.steps,
            bottom_force: self.bottom_force,
            top_force: self.top_force,
            bottom_impulse: self.bottom_impulse,
            worst_overlap: self.worst_overlap,
            ledger: self.ledger,
        }
    }

    /// Take over a checkpoint's state, keeping this simulation's settings (law, geometry, limits,
    /// integrator). Everything the pair loops index by is checked here, once: the particle arrays
    /// have one length, the table has n + 1 ordered row starts ending at its length, every
    /// partner and plate candidate is a particle, the per-pair and per-particle arrays have their
    /// lengths. On `Err` (naming what is inconsistent) the simulation is unchanged.
    pub fn restore(&mut self, s: Saved) -> Result<(), String> {
        let n = s.particles.len();
        let t = &s.table;
        let pairs = t.nbr.len();
        if !s.particles.is_consistent(n) {
            return Err("particle arrays of different lengths".into());
        }
        if !well_formed_table(&t.start, &t.nbr, n)
            || t.shear.len() != pairs
            || s.pair_me.len() != pairs
            || t.bottom
                .iter()
                .chain(&t.top)
                .chain(&t.left)
                .chain(&t.right)
                .any(|&j| j as usize >= n)
            || [&t.x_ref, &t.y_ref, &t.bottom_shear, &t.top_shear]
                .iter()
                .any(|v| v.len() != n)
            || [&t.left_shear, &t.right_shear]
                .iter()
                .any(|v| v.len() != if self.sidewalls() { n } else { 0 })
        {
            return Err("inconsistent neighbour tables".into());
        }
        let Saved {
            particles,
            table,
            pair_me,
            drive_start,
            time,
            steps,
            bottom_force,
            top_force,
            bottom_impulse,
            worst_overlap,
            ledger,
        } = s;
        self.p = particles;
        self.plan = super::plan::Plan::default(); // made anew from the restored table
        self.nb = Neighbors::restored(table);
        self.pair_me = pair_me;
        self.plates.drive_start = drive_start;
        (self.time, self.steps) = (time, steps);
        (self.bottom_force, self.top_force) = (bottom_force, top_force);
        self.bottom_impulse = bottom_impulse;
        self.worst_overlap = worst_overlap;
        self.ledger = ledger;
        // The images follow from the build's positions (`x_ref`), so they are not stored.
        self.update_pair_shifts();
        Ok(())
    }
}
