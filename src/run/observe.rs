//! Measurements (docs/physics.md §11): the sampled time series and the phase-averaged fields.
//!
//! Observers read the simulation and never change it. All particle averages are mass-weighted
//! (paper: ⟨A⟩ = ∫Aρ / ∫ρ). The local granular temperature is T = ⟨|v − u|²⟩ with u the mean
//! velocity of the particle's horizontal slab (both components: Haff's ½ρT is the fluctuation
//! energy density); slabs are the height bins of the field grid, with one extra slab below it and
//! one above it. With `output.y_bins = 0` there is no grid: nothing is binned and the whole bed is
//! one slab (u = the mean velocity of all particles).

use crate::engine::step::Simulation;

/// One sample of the time series.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sample {
    /// Time since the drive started, s.
    pub t: f64,
    /// Bottom plate position, cm.
    pub wall_y: f64,
    /// Expansion y(t) − y_rest of the centre of mass, cm.
    pub y_exp: f64,
    /// Mass-weighted mean vertical velocity (centre-of-mass velocity), cm/s.
    pub v_y: f64,
    /// Mass-weighted mean local granular temperature τ, cm²/s².
    pub tau: f64,
    /// Bottom pressure: impulse of the bottom plate on the particles over the sampling interval
    /// divided by the interval and the width, dyn/cm.
    pub p_o: f64,
    /// Bottom pressure at the sample step, dyn/cm.
    pub p_o_inst: f64,
}

/// The names of [`Sample`]'s series with their units, in storage order.
pub const SERIES: [(&str, &str); 7] = [
    ("t", "s"),
    ("wall_y", "cm"),
    ("y_exp", "cm"),
    ("v_y", "cm/s"),
    ("tau", "cm^2/s^2"),
    ("p_o", "dyn/cm"),
    ("p_o_inst", "dyn/cm"),
];

/// What each series of [`SERIES`] is, in its order (stored as each dataset's `description`, so
/// that a file read without the README says what it holds).
pub const SERIES_DESCRIPTIONS: [&str; 7] = [
    "time since the drive started",
    "bottom plate position y_b (A sin(2 pi f t) for the paper's drive; /config holds the waveform)",
    "centre-of-mass height minus the rest height /summary@y_rest (lab frame)",
    "mass-weighted mean vertical velocity V_y = dy/dt",
    "mass-weighted mean local granular temperature <|v - u|^2>, u the height bin's mean velocity (the whole bed's with output.y_bins = 0)",
    "force per width of the particles on the bottom plate: impulse over the sampling interval / interval",
    "force per width of the particles on the bottom plate at the sample step",
];

impl Sample {
    /// The values in the order of [`SERIES`].
    pub fn values(&self) -> [f64; 7] {
        [
            self.t,
            self.wall_y,
            self.y_exp,
            self.v_y,
            self.tau,
            self.p_o,
            self.p_o_inst,
        ]
    }
}

/// Centre-of-mass height of the particles, cm.
pub fn center_of_mass_y(sim: &Simulation) -> f64 {
    let p = &sim.particles();
    let m: f64 = p.total_mass();
    p.mass
        .iter()
        .zip(&p.y.r[0])
        .map(|(m, y)| m * y)
        .sum::<f64>()
        / m
}

/// Each species' centre-of-mass height above the bottom plate's current position y_b(t), cm,
/// in the species' order, appended to `out` (nothing without species): the series
/// `/series/y_species/<name>`.
pub fn species_heights(
    sim: &Simulation,
    kinds: &crate::scene::config::Particles,
    out: &mut Vec<f64>,
) {
    let k = kinds.species.len();
    if k == 0 {
        return;
    }
    let p = sim.particles();
    let mut sums = vec![(0.0, 0.0); k];
    for i in 0..p.len() {
        let s = &mut sums[kinds.species_of(p.id[i])];
        s.0 += p.mass[i];
        s.1 += p.mass[i] * p.y.value(i);
    }
    let plate = sim.plates().bottom(sim.time()).0;
    out.extend(sums.iter().map(|(m, my)| my / m - plate));
}

/// Height of the highest disk top, cm.
pub fn bed_top(sim: &Simulation) -> f64 {
    let p = &sim.particles();
    (0..p.len())
        .map(|i| p.y.value(i) + p.radius[i])
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Height bins (slabs) of the fields and of the temperature.
#[derive(Debug, Clone, PartialEq)]
pub struct Bins {
    /// Bottom edge, cm.
    pub y0: f64,
    /// Bin height, cm.
    pub dy: f64,
    /// Number of bins.
    pub n: usize,
}

impl Bins {
    /// `n` bins of equal height from `y0` to `y1` (cm). `n = 0`: no grid (every height is in
    /// slab 0, see [`Bins::slab`]).
    pub fn new(y0: f64, y1: f64, n: usize) -> Bins {
        Bins {
            y0,
            dy: if n > 0 { (y1 - y0) / n as f64 } else { y1 - y0 },
            n,
        }
    }

    /// Slab index: 0 below the grid, 1..=n inside, n+1 above; always 0 without a grid (n = 0:
    /// the whole bed is one slab).
    #[inline]
    pub fn slab(&self, y: f64) -> usize {
        if self.n == 0 {
            return 0;
        }
        let s = (y - self.y0) / self.dy;
        if s < 0.0 {
            0
        } else {
            (s as usize).min(self.n) + 1
        }
    }

    /// Add the area of a disk of radius `a` centred at height `y` (cm) to the bins it covers,
    /// each bin its exact share (the circular segments between the bin's edges), cm²; the parts
    /// below and above the grid are dropped. So the binned area is a true area fraction (≤ 1)
    /// however the bins compare with the disks, where crediting a disk's whole area to the bin
    /// of its centre let one-diameter bins exceed close packing.
    pub fn add_disk_area(&self, y: f64, a: f64, area: &mut [f64]) {
        if self.n == 0 || a.is_nan() || a <= 0.0 {
            return;
        }
        // Area of the disk below the line at height y + d, cm² (|d| < a).
        let below = |d: f64| {
            let d = d.clamp(-a, a);
            a * a * (-d / a).clamp(-1.0, 1.0).acos() + d * (a * a - d * d).max(0.0).sqrt()
        };
        // The disk's bottom and top in bin units.
        let (lo, hi) = ((y - a - self.y0) / self.dy, (y + a - self.y0) / self.dy);
        let n = self.n as f64;
        if hi <= 0.0 || lo >= n {
            return;
        }
        let (first, last) = (lo.max(0.0) as usize, (hi as usize).min(self.n - 1));
        if first == last && lo >= 0.0 && hi <= n {
            // Inside one bin (a third of the disks in the paper's grid): no segment.
            area[first] += std::f64::consts::PI * a * a;
            return;
        }
        // The segment below each edge inside the disk, once: a disk within one bin costs no
        // segment at all, one across an edge a single one (the observer runs this for every disk
        // at every sample).
        let mut done = if y - a < self.y0 {
            below(self.y0 - y)
        } else {
            0.0
        };
        for (b, cell) in area.iter_mut().enumerate().take(last + 1).skip(first) {
            let upper = self.y0 + (b + 1) as f64 * self.dy;
            let to = if upper >= y + a {
                std::f64::consts::PI * a * a
            } else {
                below(upper - y)
            };
            *cell += to - done;
            done = to;
        }
    }

    /// The n+1 bin edges, cm (none without a grid).
    pub fn edges(&self) -> Vec<f64> {
        if self.n == 0 {
            return Vec::new();
        }
        (0..=self.n).map(|k| self.y0 + k as f64 * self.dy).collect()
    }
}

/// Phase-averaged fields on a `[phase_bins, y_bins]` grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Fields {
    /// Height bins.
    pub bins: Bins,
    /// Number of phase bins over one cycle.
    pub phase_bins: usize,
    /// Samples that fell into each phase bin.
    pub samples: Vec<u64>,
    /// Σ m per cell, g.
    pub mass: Vec<f64>,
    /// Σ m v_y per cell, g·cm/s.
    pub momentum_y: Vec<f64>,
    /// Σ m |v − u|² per cell, erg·2.
    pub fluct: Vec<f64>,
    /// Σ disk area per cell, cm².
    pub area: Vec<f64>,
    /// The time-mean flow on an x–y grid (`output.x_bins` > 0), or none.
    pub flow: Option<Flow>,
}

/// Time-mean velocity field on a `[y_bins, x_bins]` grid over all measured samples (every
/// phase): the convection rolls of a box with sidewalls. The height bins are the fields'; the
/// x bins split [0, W) equally.
#[derive(Debug, Clone, PartialEq)]
pub struct Flow {
    /// Number of x bins.
    pub x_bins: usize,
    /// Width W of the box, cm.
    pub width: f64,
    /// Samples accumulated.
    pub samples: u64,
    /// Σ m per cell, g.
    pub mass: Vec<f64>,
    /// Σ m v_x per cell, g·cm/s.
    pub momentum_x: Vec<f64>,
    /// Σ m v_y per cell, g·cm/s.
    pub momentum_y: Vec<f64>,
}

/// The time-mean flow's values ([`Flow::values`]), `[y, x]` row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct FlowValues {
    /// Mass-weighted mean v_x, cm/s (NaN where no disk was seen).
    pub v_x: Vec<f64>,
    /// Mass-weighted mean v_y, cm/s (NaN where no disk was seen).
    pub v_y: Vec<f64>,
    /// Mean mass in the cell, g (Σ m / samples).
    pub mass: Vec<f64>,
    /// The x bin edges, cm (x_bins + 1).
    pub x_edges: Vec<f64>,
}

impl Flow {
    /// Empty accumulators for `x_bins` columns of a box `width` cm wide and `y_bins` rows.
    pub fn new(x_bins: usize, width: f64, y_bins: usize) -> Flow {
        let cells = x_bins * y_bins;
        Flow {
            x_bins,
            width,
            samples: 0,
            mass: vec![0.0; cells],
            momentum_x: vec![0.0; cells],
            momentum_y: vec![0.0; cells],
        }
    }

    /// The column of x (cm): wrapped into [0, W) (a periodic box wraps x only at its Verlet
    /// rebuilds; between sidewalls x is inside already), then clamped into the grid.
    #[inline]
    pub fn column(&self, x: f64) -> usize {
        let c = x.rem_euclid(self.width) / self.width * self.x_bins as f64;
        if c < 0.0 {
            0
        } else {
            (c as usize).min(self.x_bins - 1)
        }
    }

    /// The means per cell.
    pub fn values(&self) -> FlowValues {
        let per = |sum: &[f64]| -> Vec<f64> {
            sum.iter()
                .zip(&self.mass)
                .map(|(s, m)| if *m > 0.0 { s / m } else { f64::NAN })
                .collect()
        };
        let n = self.samples.max(1) as f64;
        FlowValues {
            v_x: per(&self.momentum_x),
            v_y: per(&self.momentum_y),
            mass: self.mass.iter().map(|m| m / n).collect(),
            x_edges: (0..=self.x_bins)
                .map(|k| self.width * k as f64 / self.x_bins as f64)
                .collect(),
        }
    }
}

/// Field values derived from the accumulators.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldValues {
    /// Area fraction, `[phase, y]` row-major.
    pub density: Vec<f64>,
    /// Mass-weighted v_y, cm/s (NaN where no particle was seen).
    pub v_y: Vec<f64>,
    /// Mass-weighted T = ⟨|v − u|²⟩, cm²/s² (NaN where no particle was seen).
    pub temperature: Vec<f64>,
    /// The time-mean flow, when accumulated (`output.x_bins` > 0).
    pub flow: Option<FlowValues>,
}

impl Fields {
    /// Empty accumulators.
    pub fn new(bins: Bins, phase_bins: usize) -> Fields {
        let cells = bins.n * phase_bins;
        Fields {
            bins,
            phase_bins,
            samples: vec![0; phase_bins],
            mass: vec![0.0; cells],
            momentum_y: vec![0.0; cells],
            fluct: vec![0.0; cells],
            area: vec![0.0; cells],
            flow: None,
        }
    }

    /// The phase bin edges, rad.
    pub fn phase_edges(&self) -> Vec<f64> {
        (0..=self.phase_bins)
            .map(|k| std::f64::consts::TAU * k as f64 / self.phase_bins as f64)
            .collect()
    }

    /// Averages: density per cell = mean area fraction over the samples of its phase bin.
    pub fn values(&self, width: f64) -> FieldValues {
        let ny = self.bins.n;
        let cell_area = width * self.bins.dy;
        let mut out = FieldValues {
            density: vec![0.0; self.mass.len()],
            v_y: vec![f64::NAN; self.mass.len()],
            temperature: vec![f64::NAN; self.mass.len()],
            flow: self.flow.as_ref().map(Flow::values),
        };
        for ph in 0..self.phase_bins {
            for b in 0..ny {
                let c = ph * ny + b;
                if self.samples[ph] > 0 {
                    out.density[c] = self.area[c] / (self.samples[ph] as f64 * cell_area);
                }
                if self.mass[c] > 0.0 {
                    out.v_y[c] = self.momentum_y[c] / self.mass[c];
                    out.temperature[c] = self.fluct[c] / self.mass[c];
                }
            }
        }
        out
    }
}

/// Computes samples and accumulates fields during the measured cycles.
#[derive(Debug, Clone, PartialEq)]
pub struct Observer {
    /// Rest centre-of-mass height y_rest, cm.
    pub y_rest: f64,
    /// Field accumulators.
    pub fields: Fields,
    /// Simulation time of the previous sample, s.
    pub last_time: f64,
    /// Bottom impulse counter at the previous sample, dyn·s.
    pub last_impulse: f64,
    // Per-slab scratch (mass, momentum x, momentum y), reused between samples.
    scratch: Vec<[f64; 3]>,
    // Per-particle scratch of one sample (slab, v_x, v_y), so that the second pass repeats no
    // division: the sampling took 2 % of a run at N = 1,000 with three per particle and pass.
    particles: Vec<(usize, f64, f64)>,
}

impl Observer {
    /// Start observing now (the next sample's p_o covers the time from here).
    pub fn new(sim: &Simulation, y_rest: f64, bins: Bins, phase_bins: usize) -> Observer {
        let slabs = bins.n + 2;
        Observer {
            y_rest,
            fields: Fields::new(bins, phase_bins),
            last_time: sim.time(),
            last_impulse: sim.bottom_impulse(),
            scratch: vec![[0.0; 3]; slabs],
            particles: Vec::new(),
        }
    }

    /// Take one sample at the simulation's current time and add it to the fields.
    pub fn sample(&mut self, sim: &Simulation) -> Sample {
        let p = &sim.particles();
        let n = p.len();
        let bins = &self.fields.bins;
        for s in self.scratch.iter_mut() {
            *s = [0.0; 3];
        }
        let (mut m_tot, mut my, mut mvy) = (0.0, 0.0, 0.0);
        self.particles.clear();
        for i in 0..n {
            let (vx, vy) = sim.velocity(i);
            let m = p.mass[i];
            let slab = bins.slab(p.y.value(i));
            self.particles.push((slab, vx, vy));
            let s = &mut self.scratch[slab];
            s[0] += m;
            s[1] += m * vx;
            s[2] += m * vy;
            m_tot += m;
            my += m * p.y.value(i);
            mvy += m * vy;
        }
        // Each slab's mean velocity (an empty slab's is never asked for).
        for s in self.scratch.iter_mut() {
            (s[1], s[2]) = (s[1] / s[0], s[2] / s[0]);
        }
        let phase = sim.plates().phase(sim.time());
        let ph = ((phase / std::f64::consts::TAU * self.fields.phase_bins as f64) as usize)
            .min(self.fields.phase_bins - 1);
        self.fields.samples[ph] += 1;
        let ny = bins.n;
        let mut fluct_tot = 0.0;
        // y_bins = 0: no field grid, nothing to bin (τ alone needs this pass).
        let binned = ny > 0;
        for (i, &(slab, vx, vy)) in self.particles.iter().enumerate() {
            let m = p.mass[i];
            let [_, ux, uy] = self.scratch[slab];
            let f = m * ((vx - ux).powi(2) + (vy - uy).powi(2));
            fluct_tot += f;
            if binned && (1..=ny).contains(&slab) {
                let c = ph * ny + slab - 1;
                self.fields.mass[c] += m;
                self.fields.momentum_y[c] += m * vy;
                self.fields.fluct[c] += f;
            }
            if let (Some(flow), true) = (self.fields.flow.as_mut(), (1..=ny).contains(&slab)) {
                let c = (slab - 1) * flow.x_bins + flow.column(p.x.value(i));
                flow.mass[c] += m;
                flow.momentum_x[c] += m * vx;
                flow.momentum_y[c] += m * vy;
            }
            if binned {
                bins.add_disk_area(
                    p.y.value(i),
                    p.radius[i],
                    &mut self.fields.area[ph * ny..(ph + 1) * ny],
                );
            }
        }
        if let Some(flow) = self.fields.flow.as_mut() {
            flow.samples += 1;
        }
        let interval = sim.time() - self.last_time;
        let impulse = sim.bottom_impulse() - self.last_impulse;
        self.last_time = sim.time();
        self.last_impulse = sim.bottom_impulse();
        let t0 = sim.plates().drive_start.unwrap_or(0.0);
        Sample {
            t: sim.time() - t0,
            wall_y: sim.plates().bottom(sim.time()).0,
            y_exp: my / m_tot - self.y_rest,
            v_y: mvy / m_tot,
            tau: fluct_tot / m_tot,
            p_o: if interval > 0.0 {
                impulse / interval / sim.width()
            } else {
                sim.bottom_force() / sim.width()
            },
            p_o_inst: sim.bottom_force() / sim.width(),
        }
    }
}

/// Mean and fluctuation δX = √(⟨X²⟩ − ⟨X⟩²) of a series (two-pass, so it is exact for long runs).
pub fn mean_std(x: &[f64]) -> (f64, f64) {
    if x.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_memory_estimate_counts_a_sample_at_its_size() {
        assert_eq!(
            std::mem::size_of::<super::Sample>() as f64,
            crate::scene::preflight::BYTES_PER_SAMPLE
        );
    }

    use super::*;

    /// Truth: geometry. A disk inside one bin puts πa² there; one straddling an edge splits it
    /// into the two circular segments, a²(θ − sin θ cos θ) with cos θ = d/a, summing to πa²;
    /// the part outside the grid is dropped.
    #[test]
    fn a_disk_splits_its_area_over_the_bins_it_covers() {
        let bins = Bins::new(0.0, 1.0, 4); // edges 0, 0.25, 0.5, 0.75, 1
        let pi = std::f64::consts::PI;
        let mut area = vec![0.0; 4];
        bins.add_disk_area(0.375, 0.1, &mut area);
        assert_eq!(area[0], 0.0);
        assert!((area[1] - pi * 0.01).abs() < 1e-15, "{area:?}");
        let a = 0.1;
        let d: f64 = 0.04; // the centre 0.04 cm above the edge at 0.5
        let mut area = vec![0.0; 4];
        bins.add_disk_area(0.5 + d, a, &mut area);
        let theta = (d / a).acos();
        let cap = a * a * (theta - theta.sin() * theta.cos()); // the segment below the edge
        assert!((area[1] - cap).abs() < 1e-15, "{area:?} vs {cap}");
        assert!((area[1] + area[2] - pi * a * a).abs() < 1e-15);
        let mut area = vec![0.0; 4];
        bins.add_disk_area(-0.05, a, &mut area); // all but the segment above y = 0 is dropped
        let theta = (0.05f64 / a).acos();
        let above = a * a * (theta - theta.sin() * theta.cos());
        assert!((area[0] - above).abs() < 1e-15, "{area:?} vs {above}");
    }

    /// Truth: the hexagonal packing's area fraction π/(2√3) = 0.9069. Disks of radius a on a
    /// triangular lattice (2a apart in a row, rows √3 a apart) fill every bin whose height is a
    /// whole number of rows to exactly that fraction, at any offset; thinner bins see the rows'
    /// profile but never more than 1. (Crediting each disk's whole area to its centre's bin gave
    /// 0 or 1.8 in one-row bins.)
    #[test]
    fn a_hexagonal_packing_fills_every_bin_to_0_9069() {
        let a = 0.1;
        let (w, rows) = (2.0 * a * 10.0, 200);
        let hex = std::f64::consts::PI / (2.0 * 3f64.sqrt());
        let row = 3f64.sqrt() * a;
        for (dy, exact) in [(row, true), (2.0 * row, true), (0.11, false), (0.05, false)] {
            let bins = Bins::new(5.037, 5.037 + 10.0 * dy, 10);
            let mut area = vec![0.0; 10];
            for r in 0..rows {
                let y = r as f64 * 3f64.sqrt() * a;
                for _ in 0..10 {
                    bins.add_disk_area(y, a, &mut area);
                }
            }
            for (b, x) in area.iter().enumerate() {
                let f = x / (w * dy);
                if exact {
                    assert!((f - hex).abs() < 1e-12, "dy {dy}: bin {b} at {f}");
                }
                assert!(f <= 1.0 + 1e-12, "dy {dy}: bin {b} at {f}");
            }
        }
    }

    #[test]
    fn mean_std_of_known_series() {
        let (m, s) = mean_std(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(m, 2.5);
        assert!((s - 1.25f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn slabs_cover_below_inside_above() {
        let b = Bins::new(0.0, 1.0, 4);
        assert_eq!(b.slab(-0.1), 0);
        assert_eq!(b.slab(0.1), 1);
        assert_eq!(b.slab(0.99), 4);
        assert_eq!(b.slab(3.0), 5);
        assert_eq!(b.edges().len(), 5);
        // No grid: one slab for every height, no edges.
        let none = Bins::new(0.0, 1.0, 0);
        assert_eq!([none.slab(-0.1), none.slab(0.5), none.slab(3.0)], [0, 0, 0]);
        assert!(none.edges().is_empty());
    }
}
