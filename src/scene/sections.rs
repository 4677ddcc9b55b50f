//! The typed sections of a scene (`[particles]`, `[contact]`, `[box]`, `[drive]`, `[run]`,
//! `[output]`, `[theory]`) and the validated [`Scene`] they make up, with units. Parsing and
//! validation ([`super::config`]) build them; everything downstream reads them.

use std::path::PathBuf;

use crate::model::contact::CundallStrack;
use crate::model::drive::Waveform;
use crate::model::laws::Law;
use crate::model::wall::Sidewalls;

/// Truncated Gaussian radius distribution, cm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadiusDist {
    /// Mean of the Gaussian, cm.
    pub mean: f64,
    /// Standard deviation of the Gaussian, cm (0 = monodisperse).
    pub std: f64,
    /// Smallest radius kept, cm (draws below are redrawn).
    pub min: f64,
    /// Largest radius kept, cm (draws above are redrawn).
    pub max: f64,
}

/// One kind of disk of a mixture (`[[particles.species]]`): its own count, density and radii.
#[derive(Debug, Clone, PartialEq)]
pub struct Species {
    /// Name, as in `/series/y_species/<name>` (`name`; default `species<k>`, k from 1).
    pub name: String,
    /// Number of disks of this species.
    pub count: usize,
    /// Areal density, g/cm².
    pub density: f64,
    /// Radius distribution, cm (a single `radius` is one of zero spread).
    pub radius: RadiusDist,
}

/// `[particles]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Particles {
    /// Number of disks N (of all species).
    pub count: usize,
    /// Areal density, g/cm² (disk mass m = density·π·a²). With species, the density of the
    /// whole bed's area: Σ n ρ ⟨a²⟩ / Σ n ⟨a²⟩ over the species, so that N ρ π ⟨a²⟩ is still the
    /// bed's mass; each disk's mass uses its species' own density.
    pub density: f64,
    /// Radius distribution; with an initial state, the state's radii (mean, population standard
    /// deviation, smallest, largest), which the preflight checks then use; with species, the
    /// pooled distribution (count-weighted mean and spread, the smallest and largest bounds).
    pub radius: RadiusDist,
    /// The species of a mixture, in the order given (`[[particles.species]]`); empty for one
    /// kind of disk given by `count`, `density` and `radius`. The disks are numbered species
    /// by species ([`Particles::species_of`]).
    pub species: Vec<Species>,
    /// The state the run starts from instead of the insertion (`particles.initial`): disks,
    /// radii and velocities as read (shared: a sweep clones its scene per point).
    pub initial: Option<std::sync::Arc<super::initial::State>>,
}

impl Particles {
    /// The species of the disk created `id`-th (`engine` particle number as created,
    /// `Particles::id`): the disks are created species by species, in the order given. 0 without
    /// species.
    pub fn species_of(&self, id: u32) -> usize {
        let mut end = 0u64;
        for (k, s) in self.species.iter().enumerate() {
            end += s.count as u64;
            if u64::from(id) < end {
                return k;
            }
        }
        self.species.len().saturating_sub(1)
    }

    /// The radii (cm) and densities (g/cm²) of the first `limit` disks the seed's generator
    /// `rng` draws (all of them for `limit` ≥ N): the one kind's radii in turn, or each species'
    /// `count` in the order given. The insertion and `check` draw the same disks.
    pub fn draw(&self, rng: &mut crate::model::rng::Rng, limit: usize) -> (Vec<f64>, Vec<f64>) {
        let one = |rng: &mut crate::model::rng::Rng, r: &RadiusDist, n: usize| -> Vec<f64> {
            (0..n)
                .map(|_| rng.truncated_normal(r.mean, r.std, r.min, r.max))
                .collect()
        };
        if self.species.is_empty() {
            let n = self.count.min(limit);
            return (one(rng, &self.radius, n), vec![self.density; n]);
        }
        let (mut radii, mut density) = (Vec::new(), Vec::new());
        for s in &self.species {
            let n = s.count.min(limit - radii.len());
            radii.extend(one(rng, &s.radius, n));
            density.extend(std::iter::repeat_n(s.density, n));
        }
        (radii, density)
    }

    /// Each kind of disk as (density g/cm², radii cm): the species, or the one kind.
    pub fn kinds(&self) -> Vec<(f64, RadiusDist)> {
        if self.species.is_empty() {
            vec![(self.density, self.radius)]
        } else {
            self.species.iter().map(|s| (s.density, s.radius)).collect()
        }
    }

    /// The lightest disk the scene can have: (density g/cm², radius cm) of the smallest disk of
    /// the kind whose smallest disk has the least mass.
    pub fn lightest(&self) -> (f64, f64) {
        self.kinds()
            .into_iter()
            .map(|(rho, r)| (rho, r.smallest()))
            .min_by(|a, b| (a.0 * a.1 * a.1).total_cmp(&(b.0 * b.1 * b.1)))
            .unwrap_or((self.density, self.radius.smallest()))
    }
}

/// `[box]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxGeom {
    /// Width W, cm: the period in x, or the distance between the sidewalls.
    pub width: f64,
    /// Plate separation H, cm (top plate at H + y_b(t)).
    pub height: f64,
    /// Gravitational acceleration g, cm/s² (acts in −y).
    pub gravity: f64,
    /// Walls at x = 0 and x = W (`box.sidewalls`, `box.sidewalls_move`), or none (periodic x).
    pub sidewalls: Sidewalls,
}

impl BoxGeom {
    /// One line for `check`: the box's size and walls, with units.
    pub fn describe(&self) -> String {
        let walls = match self.sidewalls {
            Sidewalls::None => "x periodic (no sidewalls)",
            Sidewalls::Fixed => "sidewalls at x = 0 and W, fixed",
            Sidewalls::Moving => "sidewalls at x = 0 and W, moving with the bottom plate",
        };
        format!("W = {} cm, H = {} cm, {walls}", self.width, self.height)
    }
}

/// `[drive]`: the bottom plate's motion, by default the paper's y_b(t) = A sin(2π f t).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    /// Largest excursion |y_b| of the bottom plate, cm: the amplitude A of the sine and of the
    /// taps, the peak of the sum for harmonics.
    pub amplitude: f64,
    /// Frequency f of the drive's clock (the sine, the fundamental, one tap cycle), Hz. Phase
    /// averages and fields use its period.
    pub frequency: f64,
    /// The waveform (`drive.waveform`, `drive.phase`, `drive.harmonics`, `drive.tap_every`).
    pub waveform: Waveform,
}

impl Drive {
    /// The paper's drive: A sin(2π f t), A in cm, f in Hz.
    pub fn sine(amplitude: f64, frequency: f64) -> Drive {
        Drive {
            amplitude,
            frequency,
            waveform: Waveform::Sine {
                amplitude,
                phase: 0.0,
            },
        }
    }

    /// Angular frequency ω = 2π f, rad/s.
    pub fn omega(&self) -> f64 {
        std::f64::consts::TAU * self.frequency
    }

    /// The plate's largest speed v_w, cm/s (2π A f for the sine).
    pub fn peak_velocity(&self) -> f64 {
        match self.waveform {
            Waveform::Harmonics { .. } => self.waveform.peaks().velocity * self.omega(),
            _ => std::f64::consts::TAU * self.amplitude * self.frequency,
        }
    }

    /// The plate's largest acceleration, cm/s² (A ω² for the sine): Γ g.
    pub fn peak_acceleration(&self) -> f64 {
        let w = self.omega();
        match self.waveform {
            Waveform::Harmonics { .. } => self.waveform.peaks().acceleration * w * w,
            _ => self.amplitude * w * w,
        }
    }

    /// One line for `check`: the waveform and its constants, with units.
    pub fn describe(&self) -> String {
        let f = self.frequency;
        match self.waveform {
            Waveform::Sine { amplitude, phase } => {
                format!("sine, A = {amplitude} cm, f = {f} Hz, phase {phase} rad")
            }
            Waveform::Harmonics { phase, .. } => {
                let terms: Vec<String> = self
                    .waveform
                    .terms()
                    .iter()
                    .map(|h| {
                        format!(
                            "{} cm sin({}(w t + {phase}) + {})",
                            h.amplitude, h.n, h.phase
                        )
                    })
                    .collect();
                format!(
                    "harmonics of f = {f} Hz: {} (peak |y_b| = {:.6} cm)",
                    terms.join(" + "),
                    self.amplitude
                )
            }
            Waveform::Taps { amplitude, every } => format!(
                "taps, one cycle of A = {amplitude} cm at f = {f} Hz every {every} cycles \
                 ({:.6} s), the plate at rest between",
                every as f64 / f
            ),
        }
    }

    /// Whether the waveform is a sine (of any phase).
    pub fn is_sine(&self) -> bool {
        matches!(self.waveform, Waveform::Sine { .. })
    }

    /// Whether this is the paper's drive (a sine from phase 0): the kinetic theory and the
    /// paper's figures assume it.
    pub fn is_papers(&self) -> bool {
        matches!(self.waveform, Waveform::Sine { phase, .. } if phase == 0.0)
    }
}

/// `[run]`: time step and protocol.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunParams {
    /// Time step, s. With `run.dt = "auto"` a provisional, stable value until the step is chosen
    /// ([`DtRule::Auto`]; `study::timestep::resolve`).
    pub dt: f64,
    /// Where `dt` comes from: given, or to be chosen for `tolerance`.
    pub dt_rule: DtRule,
    /// The accuracy the step is chosen for (`run.tolerance`, relative; default 10⁻³): with
    /// `run.dt = "auto"` the largest accurate step is chosen for it; with a given dt, `check`
    /// reports whether it is met (docs/physics.md §9.4).
    pub tolerance: f64,
    /// RNG seed (insertion); same seed → same run.
    pub seed: u64,
    /// Relaxation steps with the plates fixed.
    pub relax_steps: u64,
    /// Vibration cycles discarded before measuring.
    pub warmup_cycles: u64,
    /// Measured vibration cycles.
    pub measure_cycles: u64,
    /// Samples per cycle of the time series.
    pub samples_per_cycle: u64,
    /// Verlet skin, cm (pairs closer than a_i + a_j + skin are listed). Default 0.04 cm, chosen
    /// by measurement (BENCHMARKS.md, row "Verlet table with a skin": 9.6 % fewer instructions
    /// per vibrating step than 0.02 cm at N = 1,000, the rebuilds being rarer).
    pub skin: f64,
    /// Time integrator (`"gear5"`, the paper's, or `"verlet"`).
    pub integrator: crate::model::integrate::Integrator,
    /// Overlap, as a fraction of the smaller radius, at which the run stops as unphysical.
    pub max_overlap: f64,
    /// Write a checkpoint every this many cycles (of 1/f in simulated time, relaxation included);
    /// 0 = by wall time instead, every `checkpoint_minutes`.
    pub checkpoint_every: u64,
    /// With `checkpoint_every = 0`: wall-clock minutes between checkpoints.
    pub checkpoint_minutes: f64,
}

/// How the scene's time step was set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DtRule {
    /// `run.dt` is a number.
    Given,
    /// `run.dt = "auto"`, not chosen yet: `dt` is only a stable placeholder and the scene cannot
    /// be run.
    Auto,
    /// `run.dt = "auto"` and the step has been chosen for `tolerance` (`dt` holds it).
    Chosen,
}

/// `[output]`.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputParams {
    /// HDF5 file to write.
    pub path: PathBuf,
    /// Number of height bins of the phase-averaged fields; 0 = no fields (nothing is binned,
    /// `/fields` holds no datasets, and τ is taken about the whole bed's mean velocity).
    pub y_bins: usize,
    /// Number of phase bins of the phase-averaged fields.
    pub phase_bins: usize,
    /// Number of x bins of the time-mean flow field (`/fields/flow_*` on the height bins'
    /// rows); 0 = none.
    pub x_bins: usize,
    /// Top of the field grid, cm above y = 0; `None` = twice the bed top at rest.
    pub y_max: Option<f64>,
    /// CSV file the final state is written to (`output.final_state`; the columns of
    /// `particles.initial`), `None` = not written.
    pub final_state: Option<PathBuf>,
    /// Particle snapshots (`output.snapshot_*`), written to the run file in H5MD.
    pub snapshots: Snapshots,
}

/// When particle snapshots are taken (`output.snapshot_every`, `snapshot_from`,
/// `snapshot_cycles`), in drive cycles counted from the drive's start. With snapshots on, the
/// relaxed packing (cycle 0) and the final state are always frames too.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshots {
    /// Cycles between frames; 0 = no snapshots.
    pub every: f64,
    /// First frame of the periodic window, cycles after the drive starts.
    pub from: f64,
    /// Length of the periodic window, cycles; 0 = to the end of the run.
    pub cycles: f64,
}

impl Snapshots {
    /// True when frames are taken at all.
    pub fn on(&self) -> bool {
        self.every > 0.0
    }

    /// The periodic frames' times, cycles after the drive starts, for a drive of `total` cycles
    /// (warm-up + measure): `from`, `from + every`, … up to the window's end (a frame within
    /// 10⁻⁹ of a cycle of it still counts, so 0.05 × 20 reaches 1). Empty without snapshots.
    pub fn times(&self, total: f64) -> impl Iterator<Item = f64> + '_ {
        let end = if self.cycles > 0.0 {
            (self.from + self.cycles).min(total)
        } else {
            total
        };
        let n = if self.on() && self.from <= end {
            ((end - self.from) / self.every + 1e-9).floor() as u64 + 1
        } else {
            0
        };
        (0..n).map(move |k| self.from + k as f64 * self.every)
    }

    /// Most frames a run of `total` drive cycles stores: the periodic ones, the relaxed packing
    /// and the final state.
    pub fn max_frames(&self, total: f64) -> usize {
        if self.on() {
            self.times(total).count() + 2
        } else {
            0
        }
    }
}

/// `[theory]`: the undetermined constants of Haff's kinetic theory as used by L97 §3
/// ([`crate::study::analysis::theory`]). Only the analysis reads them; the simulation never does.
/// Defaults: t = q = r = a = 1 (O(1) constants whose L95 fits could not be read), γ and e_w from
/// the contact law (see the fields).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TheoryParams {
    /// Pressure constant t (p = t d ρ T/s), default 1.
    pub t: f64,
    /// Viscosity constant q (η = q d² ρ √T/s), default 1.
    pub q: f64,
    /// Conductivity constant r (K = r d² √T/s), default 1.
    pub r: f64,
    /// Dissipation constant γ (I = γ ρ T^{3/2}/s); `None` (key < 0, the default) = 1 − e² with e
    /// the particle–particle restitution of the contact law (γ ∝ energy lost per collision).
    pub gamma: Option<f64>,
    /// Particle–wall restitution e_w; `None` (key < 0, the default) = the contact law's value
    /// for the mean disk on a plate.
    pub e_w: Option<f64>,
    /// Moving-boundary constant a of L95, default 1.
    pub a: f64,
}

/// A validated scene: everything the engine and the observers need, with units.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Particle population.
    pub particles: Particles,
    /// Contact law constants as given (`[contact]`; the linear law's record, whatever
    /// `contact.law` is: its units are the law's, see [`Scene::law`]).
    pub contact: CundallStrack,
    /// The contact law the engine runs (`contact.law` with the constants of `contact`).
    pub law: Law,
    /// The plates' constants (`[contact.wall]`; each one the particles' value unless given),
    /// in the same record as [`Scene::contact`].
    pub wall: CundallStrack,
    /// The law between particles and plates: `contact.law` with the constants of `wall`.
    pub wall_law: Law,
    /// Box geometry and gravity.
    pub geometry: BoxGeom,
    /// Plate drive.
    pub drive: Drive,
    /// Time stepping and protocol.
    pub run: RunParams,
    /// Output settings.
    pub output: OutputParams,
    /// Kinetic-theory constants for the analysis.
    pub theory: TheoryParams,
    /// The effective TOML text (file with overrides applied, every default written out), stored
    /// as provenance.
    pub effective_toml: String,
}
