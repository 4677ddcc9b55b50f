//! The whole analysis of one run file (what `grainbox analyze` prints and stores, and what
//! `grainbox plot` draws), with the kinetic-theory values beside it.

use std::f64::consts::TAU;
use std::fmt::Write as _;

use super::theory::{Constants, Inputs, Theory};
use super::{
    bed_range, decay_length, mean_std, phase_average, power_spectrum, wave_front, wave_speed,
    LineFit, PeakRatio, PhaseAverage, Spectrum, WaveFront,
};
use crate::io::runfile::{AnalysisRecord, FieldMaps, RunFile};

/// Phase bins of the phase averages of V_y and p_o (paper: 100).
pub const PHASE_BINS: usize = 100;

/// A front with its fits.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontFit {
    /// φ_max(y) and the peak values.
    pub front: WaveFront,
    /// Wave speed (cm/s), its standard error and the line fitted to φ_max(y), if it could be fitted.
    pub speed: Option<(f64, f64, LineFit)>,
    /// Decay length (cm) of the peak, its standard error and the line fitted to its logarithm.
    pub decay: Option<(f64, f64, LineFit)>,
}

/// Analysis of the fields (absent for a killed run: fields are written at the end).
#[derive(Debug, Clone, PartialEq)]
pub struct FieldAnalysis {
    /// The maps.
    pub maps: FieldMaps,
    /// Fit range [y_lo, y_hi] of the wave speeds and decay lengths, cm (see
    /// [`super::bed_range`]).
    pub fit_range: Option<(f64, f64)>,
    /// v_y front.
    pub v_y: FrontFit,
    /// T front.
    pub temperature: FrontFit,
    /// Time-mean area fraction per height bin.
    pub density_mean: Vec<f64>,
    /// Time-mean temperature per height bin, cm²/s².
    pub temperature_mean: Vec<f64>,
}

/// One species' centre-of-mass height above the plate (`/series/y_species/<name>`), cm.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeciesHeight {
    /// The species' name.
    pub name: String,
    /// Mean over the samples, cm.
    pub mean: f64,
    /// Fluctuation √(⟨h²⟩ − ⟨h⟩²), cm.
    pub std: f64,
    /// Mean over each whole drive cycle, cm (the period-doubled bed alternates within it).
    pub per_cycle: Vec<f64>,
}

impl SpeciesHeight {
    /// The statistics of the series `y` (cm) sampled `per_cycle` times a cycle.
    pub fn of(name: &str, y: &[f64], per_cycle: usize) -> SpeciesHeight {
        let (mean, std) = crate::run::observe::mean_std(y);
        SpeciesHeight {
            name: name.to_string(),
            mean,
            std,
            per_cycle: y
                .chunks_exact(per_cycle.max(1))
                .map(|c| c.iter().sum::<f64>() / c.len() as f64)
                .collect(),
        }
    }
}

/// Everything `analyze` reports about one file.
#[derive(Debug, Clone)]
pub struct RunAnalysis {
    /// The file's `complete` attribute.
    pub complete: bool,
    /// Number of samples analysed.
    pub samples: usize,
    /// Whole or partial cycles analysed (samples / samples per cycle).
    pub cycles: f64,
    /// Drive amplitude A, cm.
    pub amplitude: f64,
    /// Drive frequency f, Hz.
    pub frequency: f64,
    /// Areal density of the disks, g/cm².
    pub density: f64,
    /// Whether the box has sidewalls (the rolls of the flow field are reported only then).
    pub sidewalls: bool,
    /// Power spectrum of y_exp − ȳ_exp.
    pub spectrum: Spectrum,
    /// Dominant frequency (Hz) and its power density (cm²/Hz).
    pub dominant: (f64, f64),
    /// The drive line against the strongest other peak.
    pub drive_ratio: PeakRatio,
    /// V_y(φ).
    pub v_y_phase: PhaseAverage,
    /// p_o(φ), interval-averaged bottom pressure.
    pub p_o_phase: PhaseAverage,
    /// p_o(φ) sampled instantaneously.
    pub p_o_inst_phase: PhaseAverage,
    /// (name, mean, fluctuation) of y_exp (cm), v_y (cm/s), tau (cm²/s²), p_o, p_o_inst (dyn/cm).
    pub stats: Vec<(&'static str, f64, f64)>,
    /// Field analysis, when the file has fields.
    pub fields: Option<FieldAnalysis>,
    /// The bed's compaction between taps (`drive.waveform = "taps"` with `drive.tap_every` ≥ 2).
    pub compaction: Option<super::taps::Compaction>,
    /// A large intruder's way up through the snapshots (a disk at least twice any other's
    /// radius, `output.snapshot_every`); none when the snapshots cannot be read.
    pub intruder: Option<super::intruder::Intruder>,
    /// A mixture's species' heights (`/series/y_species/<name>`); empty for one kind.
    pub species: Vec<SpeciesHeight>,
    /// Kinetic theory for this scene.
    pub theory: Theory,
    /// How the theory's γ and e_w were chosen, for the report.
    pub theory_note: String,
    /// The run's stored configuration (every key, defaults included), TOML.
    pub config: String,
}

fn front_fit(map: &crate::study::analysis::Map, f: f64, range: Option<(f64, f64)>) -> FrontFit {
    let front = wave_front(map);
    let (speed, decay) = match range {
        Some((lo, hi)) => (
            wave_speed(&front, f, lo, hi),
            decay_length(&front.y, &front.peak, lo, hi),
        ),
        None => (None, None),
    };
    FrontFit {
        front,
        speed,
        decay,
    }
}

/// Scalars over the fit range that the validation table reads (docs/physics.md §15, check
/// table rows 15–17, 19).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BedMetrics {
    /// Mean over the range's height bins of (max − min over φ of ρ(y, φ)) / time-mean ρ(y).
    pub density_variation: f64,
    /// Circular mean over the range of φ_max(T) − φ_max(v_y), rad in (−π, π].
    pub phase_offset: f64,
    /// Time for the v_y crest to cross the range, periods (slope × range / 2π).
    pub travel_periods: Option<f64>,
    /// Slope of φ_max(y) of v_y fitted over the lower and the upper half of the range, rad/cm.
    pub slopes_lower_upper: (Option<f64>, Option<f64>),
}

impl FieldAnalysis {
    /// The [`BedMetrics`] over the fit range (NaN / None without a range).
    pub fn bed_metrics(&self) -> BedMetrics {
        let nan = BedMetrics {
            density_variation: f64::NAN,
            phase_offset: f64::NAN,
            travel_periods: None,
            slopes_lower_upper: (None, None),
        };
        let Some((lo, hi)) = self.fit_range else {
            return nan;
        };
        let d = &self.maps.density;
        let y = d.y_centers();
        let inside: Vec<usize> = (0..d.y_bins())
            .filter(|&k| y[k] >= lo && y[k] <= hi)
            .collect();
        let var: Vec<f64> = inside
            .iter()
            .map(|&k| {
                let col: Vec<f64> = (0..d.phase_bins()).map(|p| d.get(p, k)).collect();
                let mx = col.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let mn = col.iter().copied().fold(f64::INFINITY, f64::min);
                (mx - mn) / self.density_mean[k]
            })
            .collect();
        let (mut c, mut s) = (0.0, 0.0);
        for &k in &inside {
            let dphi = self.temperature.front.phase[k] - self.v_y.front.phase[k];
            if dphi.is_finite() {
                c += dphi.cos();
                s += dphi.sin();
            }
        }
        let fv = &self.v_y.front;
        let mid = 0.5 * (lo + hi);
        let slope = |a: f64, b: f64| super::fit_line(&fv.y, &fv.phase, a, b).map(|f| f.slope);
        BedMetrics {
            density_variation: var.iter().sum::<f64>() / var.len() as f64,
            phase_offset: s.atan2(c),
            travel_periods: self.v_y.speed.map(|(_, _, f)| f.slope * (hi - lo) / TAU),
            slopes_lower_upper: (slope(lo, mid), slope(mid, hi)),
        }
    }
}

impl RunAnalysis {
    /// The rolls of the time-mean flow between sidewalls ([`super::flow::rolls`]); none in a
    /// periodic box, which has no walls to measure them against, or without a flow field.
    pub fn rolls(&self) -> Option<super::flow::Rolls> {
        if !self.sidewalls {
            return None;
        }
        let flow = self.fields.as_ref()?.maps.flow.as_ref()?;
        super::flow::rolls(flow)
    }

    /// Analyse a run file. Needs at least two samples.
    pub fn compute(run: &RunFile) -> Result<RunAnalysis, String> {
        let s = &run.series;
        if s.t.len() < 2 {
            return Err(format!(
                "{}: only {} samples stored: nothing to analyse (the run stopped before measuring)",
                run.path.display(),
                s.t.len()
            ));
        }
        let scene = &run.scene;
        let f = scene.drive.frequency;
        let spc = scene.run.samples_per_cycle as f64;
        let dt = 1.0 / (f * spc);
        let (y_mean, _) = mean_std(&s.y_exp);
        let centred: Vec<f64> = s.y_exp.iter().map(|y| y - y_mean).collect();
        let spectrum = power_spectrum(&centred, dt);
        let dominant = spectrum.dominant();
        let drive_ratio = spectrum.drive_ratio(f);
        let stats = [
            ("y_exp", &s.y_exp),
            ("v_y", &s.v_y),
            ("tau", &s.tau),
            ("p_o", &s.p_o),
            ("p_o_inst", &s.p_o_inst),
        ]
        .into_iter()
        .map(|(n, x)| {
            let (m, sd) = mean_std(x);
            (n, m, sd)
        })
        .collect();

        let fields = run.fields.as_ref().map(|maps| {
            let density_mean = maps.density.time_mean();
            let y = maps.density.y_centers();
            let fit_range = bed_range(&y, &density_mean);
            FieldAnalysis {
                v_y: front_fit(&maps.v_y, f, fit_range),
                temperature: front_fit(&maps.temperature, f, fit_range),
                temperature_mean: maps.temperature.time_mean(),
                density_mean,
                fit_range,
                maps: maps.clone(),
            }
        });

        let derived = crate::run::protocol::derive(scene);
        let total_mass = run
            .summary
            .get("total_mass")
            .copied()
            .unwrap_or(derived.seeded_mass);
        let y_rest = run.summary.get("y_rest").copied().unwrap_or(f64::NAN);
        let th = &scene.theory;
        let e_pp = derived.pp.restitution;
        let constants = Constants {
            t: th.t,
            q: th.q,
            r: th.r,
            gamma: th.gamma.unwrap_or(1.0 - e_pp * e_pp),
            e_w: th.e_w.unwrap_or(derived.pw.restitution),
            a: th.a,
        };
        let theory_note = format!(
            "t = {}, q = {}, r = {}, gamma = {:.4} ({}), e_w = {:.4} ({}), a = {}; y_o = 2 y_rest, d = 2 <a>",
            constants.t,
            constants.q,
            constants.r,
            constants.gamma,
            if th.gamma.is_some() { "[theory]" } else { "1 - e^2, contact law" },
            constants.e_w,
            if th.e_w.is_some() { "[theory]" } else { "contact law, mean disk" },
            constants.a
        );
        let theory = Theory::new(
            Inputs {
                amplitude: scene.drive.amplitude,
                frequency: f,
                gravity: scene.geometry.gravity,
                total_mass,
                width: scene.geometry.width,
                y_o: 2.0 * y_rest,
                d: 2.0 * scene.particles.radius.mean,
            },
            constants,
        );
        let compaction = match scene.drive.waveform {
            crate::model::drive::Waveform::Taps { every, .. } => super::taps::compaction(
                &s.t,
                &s.y_exp,
                y_rest,
                total_mass / scene.particles.density,
                scene.geometry.width,
                1.0 / f,
                every,
            ),
            _ => None,
        };
        // Snapshots are optional and the rest of the analysis does not need them: a file
        // without them, or with a frame that cannot be read, has no intruder reading.
        let intruder = crate::io::frames::FrameFile::open(&run.path)
            .ok()
            .and_then(|frames| super::intruder::follow(&frames, f).ok().flatten());
        Ok(RunAnalysis {
            species: s
                .y_species
                .iter()
                .map(|(name, y)| SpeciesHeight::of(name, y, spc as usize))
                .collect(),
            compaction,
            intruder,
            complete: run.complete,
            samples: s.t.len(),
            cycles: s.t.len() as f64 / spc,
            amplitude: scene.drive.amplitude,
            frequency: f,
            density: scene.particles.density,
            sidewalls: scene.geometry.sidewalls.on(),
            spectrum,
            dominant,
            drive_ratio,
            v_y_phase: phase_average(&s.t, &s.v_y, f, PHASE_BINS),
            p_o_phase: phase_average(&s.t, &s.p_o, f, PHASE_BINS),
            p_o_inst_phase: phase_average(&s.t, &s.p_o_inst, f, PHASE_BINS),
            stats,
            fields,
            theory,
            theory_note,
            config: run.config_text.clone(),
        })
    }

    /// (mean, fluctuation) of a series by name ("y_exp", "v_y", "tau", "p_o", "p_o_inst").
    pub fn stat(&self, name: &str) -> (f64, f64) {
        self.stats
            .iter()
            .find(|s| s.0 == name)
            .map_or((f64::NAN, f64::NAN), |s| (s.1, s.2))
    }

    /// The summary table: measurement beside the kinetic theory, one quantity per row, every
    /// number to four significant digits ([`sig`]) with its unit, no line over
    /// [`TABLE_WIDTH`] columns (a cell too long for its column continues on the next line).
    pub fn table(&self) -> String {
        let th = &self.theory;
        let mut o = String::new();
        let cyc = |ph: f64| ph / TAU;
        let unit = |x: f64, u: &str| format!("{} {u}", sig(x));
        let line = |o: &mut String, text: String| {
            for l in wrap(&text, TABLE_WIDTH, "  ") {
                let _ = writeln!(o, "{l}");
            }
        };
        line(
            &mut o,
            format!(
                "drive: A = {}, f = {}, Af = {}, Gamma = {}, v_w = {}, Mg/W = {}",
                unit(self.amplitude, "cm"),
                unit(self.frequency, "Hz"),
                unit(self.amplitude * self.frequency, "cm/s"),
                sig(th.accel),
                unit(th.v_w, "cm/s"),
                unit(th.mean_p_o, "dyn/cm")
            ),
        );
        line(
            &mut o,
            format!(
                "data: {} samples = {} cycles{}",
                self.samples,
                sig(self.cycles),
                if self.complete {
                    ""
                } else {
                    " (INCOMPLETE run: complete = false; analysing the samples stored so far)"
                }
            ),
        );
        let mut rows: Vec<(String, String, String)> = vec![(
            "quantity".into(),
            "measured".into(),
            "kinetic theory (L97 §3)".into(),
        )];
        let mut row = |q: &str, m: String, t: String| rows.push((q.into(), m, t));
        row(
            "dominant frequency of y_exp",
            format!(
                "{} (bin {})",
                unit(self.dominant.0, "Hz"),
                unit(self.spectrum.df, "Hz")
            ),
            format!("{} (the driving mode)", unit(self.frequency, "Hz")),
        );
        let r = &self.drive_ratio;
        row(
            "power at f / strongest other peak",
            format!(
                "{} (other peak at {})",
                sig(r.ratio),
                unit(r.other_frequency, "Hz")
            ),
            "-".into(),
        );
        let (vm, vs) = self.stat("v_y");
        row(
            "mean V_y, dV_y",
            format!("{}, {}", unit(vm, "cm/s"), unit(vs, "cm/s")),
            format!("0 cm/s, v_w/sqrt2 = {}", unit(th.dv_y, "cm/s")),
        );
        let (v, ph) = self.v_y_phase.max();
        row(
            "max V_y(phi) at phase",
            format!(
                "{} at {} ({} cycle)",
                unit(v, "cm/s"),
                unit(ph, "rad"),
                sig(cyc(ph))
            ),
            format!(
                "v_w = {} at {}",
                unit(th.max_v_y, "cm/s"),
                unit(th.phase_max_v_y, "rad")
            ),
        );
        row(
            "V_y(phi) power in fundamental",
            sig(self.v_y_phase.fundamental_fraction()),
            "1 (sinusoid)".into(),
        );
        let (pm, ps) = self.stat("p_o");
        row(
            "mean p_o, dp_o (interval avg)",
            format!("{}, {}", unit(pm, "dyn/cm"), unit(ps, "dyn/cm")),
            format!(
                "Mg/W = {}, {}",
                unit(th.mean_p_o, "dyn/cm"),
                unit(th.dp_o, "dyn/cm")
            ),
        );
        let (p, pph) = self.p_o_phase.max();
        row(
            "max p_o(phi) at phase",
            format!(
                "{} at {} ({} cycle)",
                unit(p, "dyn/cm"),
                unit(pph, "rad"),
                sig(cyc(pph))
            ),
            format!(
                "(Mg/W)(1+Gamma) = {} at {}",
                unit(th.max_p_o, "dyn/cm"),
                unit(th.phase_max_p_o, "rad")
            ),
        );
        let (pi, piph) = self.p_o_inst_phase.max();
        let (_, pis) = self.stat("p_o_inst");
        row(
            "max p_o_inst(phi), dp_o_inst",
            format!(
                "{} at {}, {}",
                unit(pi, "dyn/cm"),
                unit(piph, "rad"),
                unit(pis, "dyn/cm")
            ),
            "(same)".into(),
        );
        let (ym, ys) = self.stat("y_exp");
        let (tm, ts) = self.stat("tau");
        row(
            "mean y_exp, dy_exp",
            format!("{}, {}", unit(ym, "cm"), unit(ys, "cm")),
            format!(
                "-, rigid block A/sqrt2 = {}",
                unit(self.amplitude / 2f64.sqrt(), "cm")
            ),
        );
        row(
            "mean tau, dtau",
            format!("{}, {}", unit(tm, "cm^2/s^2"), unit(ts, "cm^2/s^2")),
            "-".into(),
        );
        for h in &self.species {
            row(
                &format!("height of species {}, dh", h.name),
                format!("{}, {}", unit(h.mean, "cm"), unit(h.std, "cm")),
                "- (one kind of disk in the theory)".into(),
            );
        }
        if let Some(c) = &self.compaction {
            let last = c.phi.len() - 1;
            row(
                "packing fraction at rest, taps",
                format!(
                    "{} before the first tap, {} after {} (A/(2 W y_cm)); d phi / d ln(1 + n) {}",
                    sig(c.phi[0]),
                    sig(c.phi[last]),
                    c.taps[last],
                    sig(c.log_slope)
                ),
                "- (no compaction in the theory)".into(),
            );
            row(
                "log law phi_f - dphi/(1 + B ln(1 + n/tau))",
                match &c.fit {
                    Some(l) => format!(
                        "phi_f {}, dphi {}, B {}, tau {} taps (rms {}){}",
                        sig(l.phi_f),
                        sig(l.delta),
                        sig(l.b),
                        sig(l.tau),
                        sig(l.rms),
                        if l.at_bound {
                            "; a constant at the edge of its range: the taps do not pin the law"
                        } else {
                            ""
                        }
                    ),
                    None => format!(
                        "not fitted (needs at least {} taps)",
                        super::taps::MIN_TAPS_FOR_FIT
                    ),
                },
                "Knight et al. 1995".into(),
            );
        }
        if let Some(b) = &self.intruder {
            let last = b.height.len() - 1;
            row(
                &format!("intruder (disk {}, a = {})", b.index, unit(b.radius, "cm")),
                format!(
                    "centre {} -> {} above the plate in {} cycles (surface {} -> {}); {}",
                    sig(b.height[0]),
                    unit(b.height[last], "cm"),
                    sig(b.cycles[last]),
                    sig(b.surface[0]),
                    unit(b.surface[last], "cm"),
                    match b.surfaced {
                        Some(c) => format!("its top reached the surface after {} cycles", sig(c)),
                        None => "not at the surface yet".into(),
                    }
                ),
                "- (Brazil-nut effect)".into(),
            );
        }
        match &self.fields {
            None => row(
                "fields",
                "not in the file (written when a run completes): maps, fronts, decay skipped"
                    .into(),
                String::new(),
            ),
            Some(fa) => {
                let range = fa
                    .fit_range
                    .map_or("none (no dense bins)".into(), |(a, b)| {
                        format!(
                            "y in [{}, {}] (time-mean area fraction >= half its max)",
                            sig(a),
                            unit(b, "cm")
                        )
                    });
                row("fit range of fronts and decays", range, String::new());
                if let Some(r) = self.rolls() {
                    row(
                        "time-mean v_y: walls, middle",
                        format!("{}, {}", unit(r.walls, "cm/s"), unit(r.middle, "cm/s")),
                        "- (no rolls in the theory)".into(),
                    );
                    row(
                        "roll speed (middle - walls)/2",
                        format!(
                            "{} ({})",
                            unit(r.speed, "cm/s"),
                            if r.speed > 0.0 {
                                "up in the middle, down at the walls"
                            } else {
                                "down in the middle, up at the walls"
                            }
                        ),
                        String::new(),
                    );
                }
                for (name, ff) in [("v_y", &fa.v_y), ("T", &fa.temperature)] {
                    row(
                        &format!("wave speed from phi_max(y) of {name}"),
                        ff.speed.map_or("no fit".into(), |(c, e, fit)| {
                            format!("{} +- {} ({} bins)", sig(c), unit(e, "cm/s"), fit.n)
                        }),
                        "infinite (block moves as one)".into(),
                    );
                    if let (Some((_, _, fit)), Some((lo, hi))) = (ff.speed, fa.fit_range) {
                        row(
                            &format!("  travel time over the range ({name})"),
                            format!("{} periods", sig(fit.slope * (hi - lo) / TAU)),
                            "0 periods".into(),
                        );
                    }
                    row(
                        &format!("decay length of peak {name}(y)"),
                        ff.decay.map_or("no fit".into(), |(l, e, _)| {
                            format!("{} +- {}", sig(l), unit(e, "cm"))
                        }),
                        if name == "v_y" {
                            "infinite (v_y peak = v_w at all y)".into()
                        } else {
                            "- (T(1) has no closed form)".into()
                        },
                    );
                }
            }
        }
        let b2 = if th.b2 > 0.0 {
            format!(
                "B^2 = {}, T0(0) = B^2 v_w^2 = {}",
                sig(th.b2),
                unit(th.b2 * th.v_w * th.v_w, "cm^2/s^2")
            )
        } else {
            format!(
                "B^2 = {} <= 0: no steady T0 with these constants (needs theory.a > {})",
                sig(th.b2),
                sig(th.min_a_for_positive_b2().unwrap_or(f64::NAN))
            )
        };
        row(
            "time-averaged theory (L97 §3)",
            format!(
                "dissipation length l = d sqrt(r/gamma) = {}",
                unit(th.ell, "cm")
            ),
            b2,
        );
        for (q, m, t) in &rows {
            let (q, m, t) = (
                wrap(q, COLUMNS[0], ""),
                wrap(m, COLUMNS[1], "  "),
                wrap(t, COLUMNS[2], "  "),
            );
            for k in 0..q.len().max(m.len()).max(t.len()) {
                let cell = |c: &[String]| c.get(k).cloned().unwrap_or_default();
                let text = format!(
                    "{:<w0$} {:<w1$} {}",
                    cell(&q),
                    cell(&m),
                    cell(&t),
                    w0 = COLUMNS[0],
                    w1 = COLUMNS[1]
                );
                let _ = writeln!(o, "{}", text.trim_end());
            }
        }
        line(&mut o, format!("theory constants: {}", self.theory_note));
        o
    }

    /// What `analyze` stores in `/analysis`.
    pub fn record(&self) -> AnalysisRecord {
        let mut r = AnalysisRecord::default();
        let th = &self.theory;
        let mut ds =
            |n: &str, v: &[f64], u: &str| r.datasets.push((n.into(), v.to_vec(), u.into()));
        ds("spectrum_frequency", &self.spectrum.frequency, "Hz");
        ds("spectrum_power", &self.spectrum.power, "cm^2/Hz");
        ds("phase", &self.v_y_phase.phase, "rad");
        ds("V_y_phase", &self.v_y_phase.mean, "cm/s");
        ds("p_o_phase", &self.p_o_phase.mean, "dyn/cm");
        ds("p_o_inst_phase", &self.p_o_inst_phase.mean, "dyn/cm");
        if let Some(b) = &self.intruder {
            ds("intruder_cycles", &b.cycles, "1");
            ds("intruder_height", &b.height, "cm");
            ds("surface_height", &b.surface, "cm");
        }
        if let Some(c) = &self.compaction {
            ds("taps", &c.taps, "1");
            ds("packing_fraction", &c.phi, "1");
        }
        if let Some(fa) = &self.fields {
            ds("y", &fa.v_y.front.y, "cm");
            ds("phi_max_v_y", &fa.v_y.front.phase, "rad");
            ds("phi_max_T", &fa.temperature.front.phase, "rad");
            ds("peak_v_y", &fa.v_y.front.peak, "cm/s");
            ds("peak_T", &fa.temperature.front.peak, "cm^2/s^2");
            ds("time_mean_T", &fa.temperature_mean, "cm^2/s^2");
            ds("time_mean_density", &fa.density_mean, "1 (area fraction)");
        }
        let mut sc = |n: &str, v: f64, u: &str| r.scalars.push((n.into(), v, u.into()));
        sc("samples", self.samples as f64, "1");
        sc("dominant_frequency", self.dominant.0, "Hz");
        sc("drive_power_ratio", self.drive_ratio.ratio, "1");
        sc(
            "other_peak_frequency",
            self.drive_ratio.other_frequency,
            "Hz",
        );
        for (n, m, s) in &self.stats {
            let u = match *n {
                "y_exp" => "cm",
                "v_y" => "cm/s",
                "tau" => "cm^2/s^2",
                _ => "dyn/cm",
            };
            sc(&format!("{n}_mean"), *m, u);
            sc(&format!("{n}_std"), *s, u);
        }
        let (v, ph) = self.v_y_phase.max();
        sc("max_V_y", v, "cm/s");
        sc("phase_max_V_y", ph, "rad");
        sc(
            "V_y_fundamental_fraction",
            self.v_y_phase.fundamental_fraction(),
            "1",
        );
        let (p, pph) = self.p_o_phase.max();
        sc("max_p_o", p, "dyn/cm");
        sc("phase_max_p_o", pph, "rad");
        let (p, pph) = self.p_o_inst_phase.max();
        sc("max_p_o_inst", p, "dyn/cm");
        sc("phase_max_p_o_inst", pph, "rad");
        sc(
            "p_o_fundamental_fraction",
            self.p_o_phase.fundamental_fraction(),
            "1",
        );
        if let Some(c) = &self.compaction {
            sc("compaction_log_slope", c.log_slope, "1");
        }
        for h in &self.species {
            sc(&format!("y_species_{}_mean", h.name), h.mean, "cm");
            sc(&format!("y_species_{}_std", h.name), h.std, "cm");
        }
        if let Some(c) = self.intruder.as_ref().and_then(|b| b.surfaced) {
            sc("intruder_surfaced_cycles", c, "1");
        }
        if let Some(l) = self.compaction.as_ref().and_then(|c| c.fit) {
            sc("compaction_phi_f", l.phi_f, "1");
            sc("compaction_delta_phi", l.delta, "1");
            sc("compaction_b", l.b, "1");
            sc("compaction_tau", l.tau, "taps");
            sc("compaction_rms", l.rms, "1");
        }
        if let Some(fa) = &self.fields {
            if let Some(r) = self.rolls() {
                sc("flow_v_y_walls", r.walls, "cm/s");
                sc("flow_v_y_middle", r.middle, "cm/s");
                sc("roll_speed", r.speed, "cm/s");
            }
            sc("v_y_field_max", fa.maps.v_y.range().1, "cm/s");
            sc("T_field_max", fa.maps.temperature.range().1, "cm^2/s^2");
            if let Some((lo, hi)) = fa.fit_range {
                sc("fit_y_lo", lo, "cm");
                sc("fit_y_hi", hi, "cm");
                let m = fa.bed_metrics();
                sc("density_cycle_variation", m.density_variation, "1");
                sc("phi_max_T_minus_v_y", m.phase_offset, "rad");
                if let Some(t) = m.travel_periods {
                    sc("travel_periods_v_y", t, "1");
                }
                if let (Some(a), Some(b)) = m.slopes_lower_upper {
                    sc("phi_max_slope_v_y_lower", a, "rad/cm");
                    sc("phi_max_slope_v_y_upper", b, "rad/cm");
                }
            }
            for (n, ff) in [("v_y", &fa.v_y), ("T", &fa.temperature)] {
                if let Some((c, e, fit)) = ff.speed {
                    sc(&format!("wave_speed_{n}"), c, "cm/s");
                    sc(&format!("wave_speed_{n}_err"), e, "cm/s");
                    sc(&format!("phi_max_slope_{n}"), fit.slope, "rad/cm");
                }
                if let Some((l, e, _)) = ff.decay {
                    sc(&format!("decay_length_{n}"), l, "cm");
                    sc(&format!("decay_length_{n}_err"), e, "cm");
                }
            }
        }
        sc("theory_v_w", th.v_w, "cm/s");
        sc("theory_Gamma", th.accel, "1");
        sc("theory_dV_y", th.dv_y, "cm/s");
        sc("theory_max_V_y", th.max_v_y, "cm/s");
        sc("theory_phase_max_V_y", th.phase_max_v_y, "rad");
        sc("theory_mean_p_o", th.mean_p_o, "dyn/cm");
        sc("theory_max_p_o", th.max_p_o, "dyn/cm");
        sc("theory_phase_max_p_o", th.phase_max_p_o, "rad");
        sc("theory_dp_o", th.dp_o, "dyn/cm");
        sc("theory_ell", th.ell, "cm");
        sc("theory_B2", th.b2, "1");
        sc("theory_y_o", th.inputs.y_o, "cm");
        sc("theory_rho_o", th.rho_o, "g/cm^2");
        r.notes
            .push(("complete_input".into(), self.complete.to_string()));
        r.notes.push((
            "spectrum".into(),
            "one-sided PSD of y_exp - mean, rectangular window, sum(P) df = mean square (Parseval)"
                .into(),
        ));
        r.notes.push((
            "fit_range".into(),
            "heights whose time-mean area fraction >= half its maximum".into(),
        ));
        r.notes
            .push(("theory_constants".into(), self.theory_note.clone()));
        r
    }
}
/// The widest line of [`RunAnalysis::table`], columns.
pub const TABLE_WIDTH: usize = 100;

/// The table's columns: quantity, measured, theory (with the two separating spaces, 100).
const COLUMNS: [usize; 3] = [34, 33, 31];

/// `x` to four significant digits: plain between 10⁻³ and 10⁵, else as `1.234e-5`; `nan` and
/// `inf` as Rust writes them.
pub fn sig(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    if x == 0.0 {
        return "0".into();
    }
    let e = x.abs().log10().floor() as i32;
    if (-3..5).contains(&e) {
        let decimals = (3 - e).max(0) as usize;
        format!("{x:.decimals$}")
    } else {
        format!("{x:.3e}")
    }
}

/// `text` in lines of at most `width` characters, broken at spaces (a word longer than the
/// width stands alone); continuation lines start with `indent`.
fn wrap(text: &str, width: usize, indent: &str) -> Vec<String> {
    let mut lines = Vec::new();
    // Leading spaces are kept (an indented label stays indented).
    let body = text.trim_start_matches(' ');
    let mut cur = " ".repeat(text.len() - body.len());
    let lead = cur.clone();
    for word in body.split(' ') {
        let len = cur.chars().count();
        if len > 0 && len + 1 + word.chars().count() > width {
            lines.push(std::mem::take(&mut cur));
            cur.push_str(indent);
        } else if len > 0 && cur != indent && cur != lead {
            cur.push(' ');
        }
        cur.push_str(word);
    }
    lines.push(cur);
    lines
}

#[cfg(test)]
mod tests {
    use super::{sig, wrap};

    #[test]
    fn four_significant_digits_plain_or_scientific() {
        assert_eq!(sig(5.432_1), "5.432");
        assert_eq!(sig(324.245), "324.2");
        assert_eq!(sig(1629.11), "1629");
        assert_eq!(sig(0.007_071), "0.007071");
        assert_eq!(sig(-0.003_826), "-0.003826");
        assert_eq!(sig(0.0), "0");
        assert_eq!(sig(1.234e-5), "1.234e-5");
        assert_eq!(sig(123_456.0), "1.235e5");
        assert_eq!(sig(f64::NAN), "NaN");
    }

    #[test]
    fn wrapping_keeps_words_and_indents() {
        let w = wrap("  travel time over the range", 12, "  ");
        assert_eq!(w, ["  travel", "  time over", "  the range"]);
        assert!(wrap("a b c", 100, "").len() == 1);
    }
}
