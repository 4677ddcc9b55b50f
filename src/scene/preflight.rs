//! Pre-flight checks: what a scene would cost and whether it can run at all, decided from the
//! scene alone before any work — the radius distribution's truncation, the memory a run holds,
//! the largest stable time step, the insertion band. Validation ([`super::config`]) refuses a
//! scene on these; `grainbox check` prints them.

use super::sections::{OutputParams, RadiusDist, RunParams};
use crate::model::integrate::Integrator;
use crate::model::law::ContactLaw;
use crate::model::laws::Law;

/// Area fraction of the loose insertion band (random sequential insertion jams near 0.55).
pub const INSERTION_PACKING: f64 = 0.3;

/// Height (cm) of the insertion band for `count` disks in width `width`: the band holds the disks
/// at area fraction [`INSERTION_PACKING`], so it scales with N/W.
pub fn insertion_band_height(count: usize, r: &RadiusDist, width: f64) -> f64 {
    filled_height(count, r, width, INSERTION_PACKING) + 2.0 * r.max
}

/// Height (cm) that `count` disks fill in width `width` (cm) at area fraction `packing`.
pub fn filled_height(count: usize, r: &RadiusDist, width: f64, packing: f64) -> f64 {
    let mean_a2 = r.mean * r.mean + r.std * r.std; // ⟨a²⟩ of the untruncated Gaussian
    count as f64 * std::f64::consts::PI * mean_a2 / (width * packing)
}

/// The box height (cm) the random insertion needs: the band ([`insertion_band_height`]) above
/// its floor, with two largest diameters' clearance below the lid and the drive's amplitude
/// `amplitude` (cm). A lower lid gets a poured bed (`run::protocol::build`).
pub fn insertion_height(count: usize, r: &RadiusDist, width: f64, amplitude: f64) -> f64 {
    insertion_band_height(count, r, width) + 4.0 * r.max + amplitude
}

/// Area fraction above which no bed of disks is packed: random close packing of polydisperse
/// disks is ≈ 0.84, and a bed poured under gravity settles looser (≈ 0.80–0.82, docs/physics.md
/// §21); the hexagonal crystal's 0.907 needs equal disks in order.
pub const DENSEST_PACKING: f64 = 0.86;

/// The lowest box height (cm) that can hold the bed at all: the disks at [`DENSEST_PACKING`],
/// with one largest radius above and the drive's amplitude `amplitude` (cm). Validation refuses
/// a lower `box.height`; between this and [`insertion_height`] the bed is poured and the run
/// says so if it does not come to rest below the lid.
pub fn densest_height(count: usize, r: &RadiusDist, width: f64, amplitude: f64) -> f64 {
    filled_height(count, r, width, DENSEST_PACKING) + r.max + amplitude
}

/// Largest |z| the generator's normal deviate can take: Box–Muller's radius √(−2 ln u₁) with
/// u₁ ≥ 2⁻⁵³ ([`crate::model::rng::Rng::normal`]), i.e. √(106 ln 2). No radius is ever drawn further than
/// this many standard deviations from the mean.
pub const NORMAL_Z_MAX: f64 = 8.571_674_348_652_905;

/// Smallest probability mass of the truncation interval accepted. Below it the CDF used to
/// compute it (|error| < 1.5·10⁻⁷ on each end) would no longer give the mass to within 0.3 %, and
/// each disk needs more than 10⁴ draws.
pub const MIN_RADIUS_MASS: f64 = 1e-4;

/// Most expected redraws N·(1/p − 1) accepted for the whole bed: 10⁹ draws take ≈ 80 s at the
/// 83 ns per draw measured in this project's test build (and `grainbox check` draws them again).
pub const MAX_RADIUS_REDRAWS: f64 = 1e9;

impl RadiusDist {
    /// Smallest radius the insertion can draw, cm: `min`, or the mean minus [`NORMAL_Z_MAX`]
    /// standard deviations if that is larger (the mean itself when monodisperse).
    pub fn smallest(&self) -> f64 {
        if self.std == 0.0 {
            self.mean
        } else {
            self.min.max(self.mean - NORMAL_Z_MAX * self.std)
        }
    }

    /// Probability mass p of the Gaussian inside `[min, max]` (1 or 0 when monodisperse).
    pub fn mass_inside(&self) -> f64 {
        if self.std == 0.0 {
            return if self.mean < self.min || self.mean > self.max {
                0.0
            } else {
                1.0
            };
        }
        normal_cdf((self.max - self.mean) / self.std)
            - normal_cdf((self.min - self.mean) / self.std)
    }

    /// Refuse an interval from which drawing `count` radii would practically never finish
    /// ([`crate::run::protocol::draw_radii`] redraws every value outside `[min, max]`): mass p below
    /// [`MIN_RADIUS_MASS`], or more than [`MAX_RADIUS_REDRAWS`] expected redraws N·(1/p − 1).
    pub fn check_mass(&self, count: usize) -> Result<(), String> {
        if self.std == 0.0 {
            if self.mean < self.min || self.mean > self.max {
                return Err(format!(
                    "monodisperse radius {} lies outside [min, max] = [{}, {}]",
                    self.mean, self.min, self.max
                ));
            }
            return Ok(());
        }
        let p = self.mass_inside();
        let redraws = count as f64 * (1.0 / p - 1.0);
        if p.is_nan() || p < MIN_RADIUS_MASS {
            return Err(format!(
                "the Gaussian (mean {}, std {}) has probability {p:.2e} inside [min, max] = [{}, {}] \
                 (at least {MIN_RADIUS_MASS:e} needed: radii outside are redrawn)",
                self.mean, self.std, self.min, self.max
            ));
        }
        if redraws.is_nan() || redraws > MAX_RADIUS_REDRAWS {
            return Err(format!(
                "the Gaussian (mean {}, std {}) has probability {p:.3} inside [min, max] = [{}, {}]: \
                 {count} disks would need {redraws:.2e} redraws (at most {MAX_RADIUS_REDRAWS:e})",
                self.mean, self.std, self.min, self.max
            ));
        }
        Ok(())
    }
}

/// Bytes per disk of everything that scales with N except the Verlet pairs, counted from the
/// layout: [`crate::model::state::Particles`] (radius, mass, 1/m, 1/I, three force/torque arrays: 7 f64;
/// x, y, θ with six Gear derivatives each: 18 f64) = 200 B; [`crate::engine::neighbor::Neighbors`] (row
/// start u32, x_ref and y_ref, the two plate shear arrays, the plate candidate lists) = 44 B; a
/// rebuild's scratch (cell index usize, sorted u32, two cell counters u32 for at most one cell
/// per disk) = 20 B; spatial renumbering (the permutation and its inverse u32, one permuted
/// column f64) = 16 B.
pub const BYTES_PER_DISK: f64 = 280.0;

/// Bytes per listed pair of the Verlet table: partner u32, δs f64, the pair's effective mass f64
/// and, at a rebuild, its entry (i, j, δs) in the contact table taken out (16 B, counted for every
/// pair).
pub const BYTES_PER_PAIR: f64 = 36.0;

/// Area fraction used to count Verlet pairs: a dense random packing of disks (random close
/// packing in 2D is ≈ 0.84; the hexagonal maximum 0.907).
const PAIR_PACKING: f64 = 0.84;

/// Bytes per measured sample: the seven f64 series values of a sample (the observer's `Sample`,
/// whose size a test in `run::observe` holds to this).
pub const BYTES_PER_SAMPLE: f64 = 56.0;

/// Bytes per cell of the phase-averaged fields: four accumulators and three derived values, f64.
pub const BYTES_PER_FIELD_CELL: f64 = 56.0;
/// Bytes per disk of one snapshot frame: x, y, v_x, v_y, ω as f64.
pub const BYTES_PER_FRAME_DISK: f64 = 40.0;

/// An estimate of the memory a run holds at its peak, bytes, from N and the layout.
///
/// A lower bound in practice: vectors that grow by pushing (the Verlet arrays) may hold up to
/// twice their length, and the program, the HDF5 library and the allocator add a few MiB. It is
/// compared with the machine's memory only to refuse runs that cannot fit at all.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryEstimate {
    /// N.
    pub count: usize,
    /// Estimated Verlet pairs per disk (half list): ½ φ (2⟨a⟩ + skin)² / ⟨a²⟩ with φ = 0.84, at
    /// most (N − 1)/2. Measured: 2.11 (N = 100) and 1.96 (N = 10⁴) in relaxed quick.toml beds,
    /// where this gives 1.95.
    pub pairs_per_disk: f64,
    /// Particle state and tables, bytes.
    pub particles: f64,
    /// The measured samples, all kept in memory until the run ends, bytes.
    pub samples: f64,
    /// The phase-averaged field grid, bytes.
    pub fields: f64,
    /// The particle snapshots (`output.snapshot_*`), all kept in memory until the run ends (a
    /// checkpoint holds them), bytes.
    pub frames: f64,
}

impl MemoryEstimate {
    /// The estimate for a scene's N, radii, skin (cm), output grid and protocol.
    pub fn of(
        count: usize,
        r: &RadiusDist,
        skin: f64,
        output: &OutputParams,
        run: &RunParams,
    ) -> MemoryEstimate {
        // (2⟨a⟩ + skin)²/⟨a²⟩ with ⟨a²⟩^½ = hypot(mean, std), as ratios so that no square
        // overflows; a disk cannot have more partners than there are other disks.
        let h = r.mean.hypot(r.std);
        let ratio = 2.0 * (r.mean / h) + skin / h;
        let n = count as f64;
        let pairs_per_disk = (0.5 * PAIR_PACKING * ratio * ratio).min(0.5 * (n - 1.0));
        MemoryEstimate {
            count,
            pairs_per_disk,
            particles: n * (BYTES_PER_DISK + pairs_per_disk * BYTES_PER_PAIR),
            samples: (run.measure_cycles as f64)
                * (run.samples_per_cycle as f64)
                * BYTES_PER_SAMPLE,
            fields: output.y_bins as f64 * output.phase_bins as f64 * BYTES_PER_FIELD_CELL,
            frames: output
                .snapshots
                .max_frames((run.warmup_cycles + run.measure_cycles) as f64)
                as f64
                * n
                * BYTES_PER_FRAME_DISK,
        }
    }

    /// Total, bytes.
    pub fn total(&self) -> f64 {
        self.particles + self.samples + self.fields + self.frames
    }

    /// Refuse a run whose estimate exceeds `machine` (bytes and where the number came from), or
    /// whose Verlet table would overflow its u32 offsets; `Err` names the key of the largest part.
    pub fn check(&self, machine: Option<(f64, &str)>) -> Result<(), (&'static str, String)> {
        let pairs = self.count as f64 * self.pairs_per_disk;
        let u32_overflow = || {
            Err((
                "particles.count",
                format!(
                    "the Verlet table would hold ~{pairs:.2e} pairs ({:.1} per disk), beyond its u32 offsets (4.29e9)",
                    self.pairs_per_disk
                ),
            ))
        };
        let total = self.total();
        let Some((limit, source)) = machine else {
            return if pairs >= u32::MAX as f64 {
                u32_overflow()
            } else {
                Ok(())
            };
        };
        if total <= limit {
            return if pairs >= u32::MAX as f64 {
                u32_overflow()
            } else {
                Ok(())
            };
        }
        let parts = [
            (self.particles, "particles.count"),
            (self.samples, "run.measure_cycles"),
            (self.fields, "output.y_bins"),
            (self.frames, "output.snapshot_every"),
        ];
        // The key of the largest part (the first of equals).
        let key = parts
            .iter()
            .fold(parts[0], |a, &b| if b.0 > a.0 { b } else { a })
            .1;
        Err((
            key,
            format!(
                "the run needs an estimated {} (disks {}: {} x ({BYTES_PER_DISK} B + {:.1} pairs x {BYTES_PER_PAIR} B); samples {}; fields {}; snapshots {}) but this machine has {} ({source})",
                bytes(total),
                bytes(self.particles),
                self.count,
                self.pairs_per_disk,
                bytes(self.samples),
                bytes(self.fields),
                bytes(self.frames),
                bytes(limit),
            ),
        ))
    }
}

/// A byte count in binary units, e.g. `1.50 GiB`.
fn bytes(b: f64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut x = b;
    let mut k = 0;
    while x >= 1024.0 && k + 1 < units.len() {
        x /= 1024.0;
        k += 1;
    }
    if k == 0 {
        format!("{x:.0} B")
    } else {
        format!("{x:.2} {}", units[k])
    }
}

/// The memory this process may use, bytes, and where that number came from: the smaller of
/// `MemTotal` in /proc/meminfo and a cgroup limit (v2 `memory.max`, v1 `memory.limit_in_bytes`),
/// where available; `None` when neither can be read (then no run is refused for memory). Read
/// once per process.
pub fn machine_memory() -> Option<(f64, &'static str)> {
    static MEM: std::sync::OnceLock<Option<(f64, &'static str)>> = std::sync::OnceLock::new();
    *MEM.get_or_init(|| {
        let meminfo = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
            t.lines()
                .find_map(|l| l.strip_prefix("MemTotal:"))
                .and_then(|v| v.trim().strip_suffix("kB"))
                .and_then(|v| v.trim().parse::<f64>().ok())
                .map(|kib| (kib * 1024.0, "MemTotal in /proc/meminfo"))
        });
        let cgroup = [
            "/sys/fs/cgroup/memory.max",
            "/sys/fs/cgroup/memory/memory.limit_in_bytes",
        ]
        .iter()
        .find_map(|p| {
            std::fs::read_to_string(p)
                .ok()
                .and_then(|t| t.trim().parse::<f64>().ok())
                .map(|b| (b, "the cgroup memory limit"))
        });
        match (meminfo, cgroup) {
            (Some(m), Some(c)) if c.0 < m.0 => Some(c),
            (Some(m), _) => Some(m),
            (None, c) => c,
        }
    })
}

/// Largest stable step of a lasting contact, in units of its contact time t_c, for Gear-5:
/// BENCHMARKS.md "Stability limits", resting contact with the scene's law (γ_n = 200 1/s), pp and
/// wall: 0.312. The largest ratio documented there (undamped: 0.180); the scene broke down at the
/// first step above it scaled to its smallest disks.
pub const GEAR5_STABLE_DT: f64 = 0.312;

/// As [`GEAR5_STABLE_DT`] for velocity Verlet: 0.639 (pp, scene law; wall 0.625, undamped 0.636,
/// i.e. ω₀ dt = 2).
pub const VERLET_STABLE_DT: f64 = 0.639;

/// Most time steps a protocol may take: 2⁵³, where step counts held in f64 stop being exact.
pub const MAX_STEPS: f64 = 9_007_199_254_740_992.0;

/// The largest time step a scene accepts: the documented stability limit ([`GEAR5_STABLE_DT`],
/// [`VERLET_STABLE_DT`]) times the contact time of the stiffest contact it can hold, two disks of
/// the smallest radius the insertion can draw ([`RadiusDist::smallest`]; m_e = m/2, R_e = a/2,
/// t_c from [`ContactLaw::stability_time`]: for the linear law its contact time as in
/// `protocol::derive`, π/ω₀ if overdamped; for a law whose stiffness grows with the impact, at
/// [`LARGEST_IMPACT`] × the scene's [`impact_speed`]).
///
/// Steps above it are refused as unstable. Steps below it are not proven stable: the limit falls
/// without damping (Gear-5: 0.180 t_c) and with strong damping, and the engine's health check
/// stops a run that blows up anyway.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DtLimit {
    /// Largest accepted dt, s.
    pub dt_max: f64,
    /// dt_max / t_c.
    pub ratio: f64,
    /// Contact time t_c of two smallest disks, s.
    pub contact_time: f64,
    /// Smallest radius, cm.
    pub radius: f64,
    /// The integrator the ratio belongs to.
    pub integrator: Integrator,
    /// Which contact sets it: `"two disks"` or, when the plates are stiff enough,
    /// `"a disk on a plate"` (each of the smallest radius).
    pub partner: &'static str,
}

impl DtLimit {
    /// The limit for disks of areal density `density` (g/cm²) drawn from `radius` under the
    /// contact law `law` (`wall` between disks and plates), integrated with `integrator`, in a
    /// scene of impact speed `impact` (cm/s, [`impact_speed`]). The shorter of the two contacts
    /// sets it: a disk on a plate (m_e = m) only when the plates are stiffer than the disks
    /// (for the linear law, k_wall > 2 k_n).
    pub fn of(
        density: f64,
        radius: &RadiusDist,
        law: &Law,
        wall: &Law,
        integrator: Integrator,
        impact: f64,
    ) -> DtLimit {
        let a = radius.smallest();
        let m = density * std::f64::consts::PI * a * a;
        let pair = law.stability_time(0.5 * m, 0.5 * a, LARGEST_IMPACT * impact);
        let plate = wall.stability_time(m, a, LARGEST_IMPACT * impact);
        let (contact_time, partner) = if plate < pair {
            (plate, "a disk on a plate")
        } else {
            (pair, "two disks")
        };
        let ratio = match integrator {
            Integrator::Gear5 => GEAR5_STABLE_DT,
            Integrator::VelocityVerlet => VERLET_STABLE_DT,
        };
        DtLimit {
            dt_max: ratio * contact_time,
            ratio,
            contact_time,
            radius: a,
            integrator,
            partner,
        }
    }

    /// The limit of the lightest kind of disk ([`DtLimit::of`] for the one kind, the least over
    /// the species of a mixture; a NaN limit wins, so that it is refused).
    pub fn for_particles(
        p: &super::sections::Particles,
        law: &Law,
        wall: &Law,
        integrator: Integrator,
        impact: f64,
    ) -> DtLimit {
        if p.species.is_empty() {
            return DtLimit::of(p.density, &p.radius, law, wall, integrator, impact);
        }
        p.kinds()
            .iter()
            .map(|(rho, r)| DtLimit::of(*rho, r, law, wall, integrator, impact))
            .reduce(|a, b| {
                if a.dt_max.is_nan() || a.dt_max <= b.dt_max {
                    a
                } else {
                    b
                }
            })
            .expect("a mixture has at least one species")
    }

    /// Why `dt` (s) is refused.
    pub fn refusal(&self, dt: f64) -> String {
        let name = match self.integrator {
            Integrator::Gear5 => "gear5",
            Integrator::VelocityVerlet => "verlet",
        };
        format!(
            "above the {name} stability limit {} t_c = {:.3e} s (t_c = {:.3e} s for {} of the smallest radius {:.4} cm; README \"When a run goes wrong\"): lower run.dt below {:.3e} s ({:.2}x too large)",
            self.ratio,
            self.dt_max,
            self.contact_time,
            self.partner,
            self.radius,
            self.dt_max,
            dt / self.dt_max
        )
    }
}

/// The largest impact speed a scene is made stable for, in units of its impact speed
/// ([`impact_speed`]): the engine's runaway bound is a disk thrown at 10× the plate's speed.
pub const LARGEST_IMPACT: f64 = 10.0;

/// A scene's typical impact speed, cm/s: the plate's largest speed `v_w` (cm/s; 2π A f for the
/// sine), or without a drive the speed of a disk of `mean_radius` (cm) falling one diameter,
/// √(4 g a) (the settling bed's). At least 1 cm/s. What `check` evaluates a speed-dependent law at.
pub fn impact_speed(v_w: f64, gravity: f64, mean_radius: f64) -> f64 {
    let v = if v_w > 0.0 {
        v_w
    } else {
        (4.0 * gravity * mean_radius).sqrt()
    };
    v.max(1.0)
}

/// Standard normal CDF, |error| < 1.5e-7 (Abramowitz & Stegun 7.1.26 on erf).
pub fn normal_cdf(z: f64) -> f64 {
    let x = z / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erf = 1.0 - poly * (-x * x).exp();
    0.5 * (1.0 + if x >= 0.0 { erf } else { -erf })
}
