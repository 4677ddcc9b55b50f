//! Run time against error, and stability limits: `cargo bench --bench accuracy`.
//!
//! For dt = 1.25e-6 … 4e-5 s and beyond (doubling until the integrator breaks down or gives
//! nonsense) and for both integrators (Gear-5, velocity Verlet) it measures
//!
//! 1. the restitution error of a head-on particle–particle collision (two equal disks of the
//!    scene's mean radius) and of a particle–plate collision, worst and mean over 20 contact-onset
//!    phases, against the linear spring–dashpot's closed form ([`accuracy::restitution`]);
//! 2. the energy error per collision of four elastic, frictionless disks ([`accuracy::energy_drift`]);
//! 3. the same restitution errors with contact-onset treatments in a local 1D copy of the collision
//!    loop ([`accuracy::restitution_1d`]; the engine is not changed);
//! 4. the stability limits dt_max/t_c ([`accuracy::stability_limit`],
//!    [`accuracy::resting_contact_limit`]);
//! 5. the paper scene `configs/lee_A0.01_f100.toml`, shortened (relaxation of the same 0.5 s of
//!    physical time at every dt, then `WARMUP` + `ACCURACY_CYCLES` cycles), same seed: ȳ_exp,
//!    δy_exp, δp_o and p̄_o/(Mg/W) − 1 with block-jackknife standard errors (10 blocks of whole
//!    cycles), their differences to the dt = 1.25e-6 s Gear-5 reference in units of the combined
//!    standard error, and the wall time per simulated second. Every dt starts from the same
//!    inserted packing, but the bed is chaotic: trajectories at different dt (or with different
//!    integrators) decorrelate within the relaxation, so the comparison is statistical — a
//!    difference of a few standard errors is noise, not a discretisation error.
//!
//! It prints Markdown tables on stdout (progress on stderr) and draws
//! `benches/results/accuracy.png`: error against cost, one line per integrator. About one minute
//! on one core of the project's VM; `ACCURACY_CYCLES=20` (measured cycles, a multiple of 10)
//! makes it faster.

use std::fmt::Write as _;
use std::time::Instant;

use grainbox::model::contact::{Collision, CundallStrack};
use grainbox::model::integrate::Integrator;
use grainbox::run::protocol::{self, Memory, Phase, Progress};
use grainbox::scene::config::{Origin, Scene};
use grainbox::study::accuracy::{
    self, block_estimate, loglog_slope, Disk, Estimate, Onset, Partner, Statistic, DEFAULT_PHASES,
};

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::FontStyle;

const SCENE: &str = include_str!("../configs/lee_A0.01_f100.toml");
const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// The time steps every measurement starts with, s; the ladder then doubles.
const BASE_DTS: [f64; 6] = [1.25e-6, 2.5e-6, 5e-6, 1e-5, 2e-5, 4e-5];
/// Reference time step of the scene, s.
const REF_DT: f64 = 1.25e-6;
/// Restitution error beyond which a collision result counts as nonsense.
const NONSENSE: f64 = 0.5;
/// Relaxation with fixed plates, s of physical time (the paper: 10⁵ steps of 5e-6 s).
const RELAX_TIME: f64 = 0.5;
/// Warm-up cycles of the shortened scene.
const WARMUP: u64 = 20;
/// Replicas of the paper-dt Gear-5 run with dt changed by k·10⁻⁷ (relative): no discretisation
/// difference, only the chaotic divergence of the packing; their spread is the run-to-run noise.
const REPLICAS: usize = 5;
/// The replicas' time step, s (the paper's).
const REPLICA_DT: f64 = 5e-6;
/// Blocks of the jackknife error bars.
const BLOCKS: usize = 10;
/// Samples per cycle: one every 2e-4 s at f = 100 Hz, so that dt up to 2e-4 s is accepted
/// (the paper samples every 1e-4 s; p_o is the impulse over the sampling interval, so δp_o here
/// is averaged over T/50).
const SAMPLES_PER_CYCLE: u64 = 50;

const INTEGRATORS: [(Integrator, &str); 2] = [
    (Integrator::Gear5, "Gear-5"),
    (Integrator::VelocityVerlet, "Verlet"),
];

/// The variants measured: each integrator with the paper's law, and with
/// `contact.onset_correction = true`.
const VARIANTS: [(Integrator, bool); 4] = [
    (Integrator::Gear5, false),
    (Integrator::VelocityVerlet, false),
    (Integrator::Gear5, true),
    (Integrator::VelocityVerlet, true),
];

/// A variant's name in the tables.
fn label(i: Integrator, onset: bool) -> String {
    if onset {
        format!("{} + onset corr.", name(i))
    } else {
        name(i).to_string()
    }
}

fn name(i: Integrator) -> &'static str {
    INTEGRATORS.iter().find(|(j, _)| *j == i).unwrap().1
}

fn config_key(i: Integrator) -> &'static str {
    match i {
        Integrator::Gear5 => "gear5",
        Integrator::VelocityVerlet => "verlet",
    }
}

/// One (integrator, dt) row of the collision measurements.
struct CollisionRow {
    integrator: Integrator,
    /// `contact.onset_correction`.
    onset: bool,
    dt: f64,
    pp: accuracy::RestitutionError,
    wall: accuracy::RestitutionError,
    energy: Option<accuracy::EnergyDrift>,
}

impl CollisionRow {
    fn broken(&self) -> bool {
        !(self.pp.worst < NONSENSE && self.wall.worst < NONSENSE)
    }
    fn worst(&self) -> f64 {
        self.pp.worst.max(self.wall.worst)
    }
}

/// One scene run.
struct SceneRow {
    integrator: Integrator,
    /// `contact.onset_correction`.
    onset: bool,
    dt: f64,
    /// Wall seconds per simulated second (whole protocol, or up to the breakdown).
    cost: f64,
    /// On-CPU seconds of the bench thread per simulated second (`/proc/thread-self/schedstat`;
    /// NaN where unavailable): the cost without the time other processes took the core.
    cpu_cost: f64,
    /// ȳ_exp, δy_exp (cm), δp_o (dyn/cm), p̄_o/(Mg/W) − 1; `None` if the run broke down.
    obs: Option<[Estimate; 4]>,
    /// Why it broke down.
    failure: Option<String>,
}

/// Progress sink that remembers how far the protocol got, for runs that break down.
struct Recorder {
    start: Instant,
    dt: f64,
    period: f64,
    relax_time: f64,
    phase: Phase,
    /// (wall s, simulated s) at the last report.
    last: (f64, f64),
}

impl Progress for Recorder {
    fn phase(&mut self, phase: Phase, _total: u64) {
        self.phase = phase;
    }
    fn advance(&mut self, done: u64) {
        let t = match self.phase {
            // (this bench's scenes are not poured: their lids are far above the bed)
            Phase::Pour | Phase::Relax => done as f64 * self.dt,
            Phase::Warmup => self.relax_time + done as f64 * self.period,
            Phase::Measure => self.relax_time + (WARMUP + done) as f64 * self.period,
        };
        self.last = (self.start.elapsed().as_secs_f64(), t);
    }
}

fn scene_for(dt: f64, integrator: Integrator, onset: bool, cycles: u64) -> Scene {
    let sets = [
        format!("run.dt={dt:e}"),
        format!("run.relax_steps={}", (RELAX_TIME / dt).round() as u64),
        format!("run.warmup_cycles={WARMUP}"),
        format!("run.measure_cycles={cycles}"),
        format!("run.samples_per_cycle={SAMPLES_PER_CYCLE}"),
        format!("run.integrator=\"{}\"", config_key(integrator)),
        format!("contact.onset_correction={onset}"),
    ];
    // The ladder runs on past the stability limit the config refuses (to find where the scene
    // breaks down): validate at the paper's step, then set the step behind the validation.
    let mut sets = sets;
    sets[0] = format!("run.dt={:e}", dt.min(5e-6));
    let mut scene = Scene::from_toml(SCENE, Origin::Default, &sets).expect("bench scene is valid");
    scene.run.dt = dt;
    scene
}

fn run_scene(dt: f64, integrator: Integrator, onset: bool, cycles: u64) -> SceneRow {
    let scene = scene_for(dt, integrator, onset, cycles);
    let period = 1.0 / scene.drive.frequency;
    let relax_time = scene.run.relax_steps as f64 * dt;
    let sim = protocol::build(&scene).expect("insertion");
    let cpu0 = on_cpu_seconds();
    let mut rec = Recorder {
        start: Instant::now(),
        dt,
        period,
        relax_time,
        phase: Phase::Relax,
        last: (0.0, 0.0),
    };
    let mut sink = Memory::default();
    let result = protocol::run(&scene, sim, &mut sink, &mut rec);
    let wall = rec.start.elapsed().as_secs_f64();
    let cpu = on_cpu_seconds() - cpu0;
    match result {
        Ok(out) => {
            let simulated = relax_time + (WARMUP + cycles) as f64 * period;
            let col = |f: fn(&grainbox::run::observe::Sample) -> f64| -> Vec<f64> {
                out.samples.iter().map(f).collect()
            };
            let y = col(|s| s.y_exp);
            let p = col(|s| s.p_o);
            let w = out.summary.weight_per_width;
            let p_rel: Vec<f64> = p.iter().map(|v| v / w - 1.0).collect();
            SceneRow {
                integrator,
                onset,
                dt,
                cost: wall / simulated,
                cpu_cost: cpu / simulated,
                obs: Some([
                    block_estimate(&y, BLOCKS, Statistic::Mean),
                    block_estimate(&y, BLOCKS, Statistic::Fluctuation),
                    block_estimate(&p, BLOCKS, Statistic::Fluctuation),
                    block_estimate(&p_rel, BLOCKS, Statistic::Mean),
                ]),
                failure: None,
            }
        }
        Err(e) => {
            // The health check's message starts "step N (t = …)": the simulated time reached.
            let msg = e.to_string();
            let step = msg
                .split("step ")
                .nth(1)
                .and_then(|r| r.split_whitespace().next())
                .and_then(|n| n.parse::<u64>().ok());
            let simulated = match step {
                Some(n) if n > 0 => n as f64 * dt,
                _ => rec.last.1 * wall / rec.last.0,
            };
            SceneRow {
                integrator,
                onset,
                dt,
                cost: wall / simulated,
                cpu_cost: cpu / simulated,
                obs: None,
                failure: Some(msg),
            }
        }
    }
}

/// Doubling ladder from the base steps up to `max`.
fn ladder(max: f64) -> Vec<f64> {
    let mut v = BASE_DTS.to_vec();
    let mut dt = *v.last().unwrap();
    while dt * 2.0 <= max * (1.0 + 1e-9) {
        dt *= 2.0;
        v.push(dt);
    }
    v
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let nproc = std::thread::available_parallelism().map_or(0, |n| n.get());
    let date = std::process::Command::new("date")
        .arg("-u")
        .arg("+%Y-%m-%d %H:%M UTC")
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default();
    format!(
        "{date}; nproc = {nproc}; CPU: {cpu}; load average at start: {}; grainbox {} ({})",
        loadavg(),
        grainbox::VERSION,
        grainbox::GIT_REV.unwrap_or("no git rev")
    )
}

/// On-CPU time of this thread so far, s (NaN where `/proc/thread-self/schedstat` is missing).
fn on_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

fn sci(x: f64) -> String {
    if x.is_nan() {
        "broke".into()
    } else if x == 0.0 {
        "0".into()
    } else {
        format!("{x:.2e}")
    }
}

fn est(e: &Estimate, scale: f64, digits: usize) -> String {
    format!(
        "{:.*} ± {:.*}",
        digits,
        e.value * scale,
        digits,
        e.stderr * scale
    )
}

fn short_dt(dt: f64) -> String {
    format!("{dt:e}")
}

fn main() {
    let t0 = Instant::now();
    let cycles: u64 = std::env::var("ACCURACY_CYCLES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    assert!(
        cycles >= BLOCKS as u64 && cycles % BLOCKS as u64 == 0,
        "ACCURACY_CYCLES must be a multiple of {BLOCKS}"
    );
    let base = scene_for(5e-6, Integrator::Gear5, false, cycles);
    let law = base.contact;
    let disk = Disk {
        radius: base.particles.radius.mean,
        density: base.particles.density,
    };
    let m = disk.mass();
    let pp_truth = Collision::of(&law, m / 2.0);
    let wall_truth = Collision::of(&law, m);
    let mut md = String::new();
    let _ = writeln!(md, "Machine: {}\n", machine());
    let _ = writeln!(
        md,
        "Mean disk: a = {} cm, m = {m:.4e} g; pp: t_c = {:.4e} s, e = {:.6}; wall: t_c = {:.4e} s, \
         e_w = {:.6}.\n",
        disk.radius,
        pp_truth.contact_time,
        pp_truth.restitution,
        wall_truth.contact_time,
        wall_truth.restitution
    );

    // 1–2. Collisions and energy, doubling until the integrator breaks down or gives nonsense.
    let mut rows: Vec<CollisionRow> = Vec::new();
    for (integrator, onset) in VARIANTS {
        let law = CundallStrack {
            onset_correction: onset,
            ..law
        };
        let mut dt = BASE_DTS[0];
        // The energy test has its own elastic law (accuracy::energy_drift): paper law only.
        let mut energy_ok = !onset;
        let mut k = 0;
        loop {
            let pp =
                accuracy::restitution(&law, disk, Partner::Disk, dt, integrator, DEFAULT_PHASES);
            let wall =
                accuracy::restitution(&law, disk, Partner::Plate, dt, integrator, DEFAULT_PHASES);
            let energy = energy_ok.then(|| accuracy::energy_drift(dt, integrator));
            if let Some(e) = &energy {
                energy_ok = e.ok() && e.per_collision < NONSENSE;
            }
            let row = CollisionRow {
                integrator,
                onset,
                dt,
                pp,
                wall,
                energy,
            };
            let stop = k + 1 >= BASE_DTS.len() && row.broken();
            eprintln!(
                "collisions {:<6} dt {dt:.3e}: pp worst {} wall worst {} energy {}",
                label(integrator, onset),
                sci(row.pp.worst),
                sci(row.wall.worst),
                row.energy.map_or("-".into(), |e| sci(e.per_collision))
            );
            rows.push(row);
            k += 1;
            if stop || dt > 4.0 * wall_truth.contact_time {
                break;
            }
            dt = if k < BASE_DTS.len() {
                BASE_DTS[k]
            } else {
                dt * 2.0
            };
        }
    }

    // 3. Onset treatments, local 1D loop.
    let onsets = [
        (Onset::Engine, "engine law"),
        (Onset::PartialStepDashpot, "partial-step dashpot"),
        (Onset::PartialStep, "partial-step dashpot + spring"),
    ];
    let mut onset_rows = Vec::new();
    for (integrator, _) in INTEGRATORS {
        for dt in BASE_DTS {
            let mut cells = Vec::new();
            for (onset, _) in onsets {
                let pp =
                    accuracy::restitution_1d(&law, m / 2.0, dt, integrator, DEFAULT_PHASES, onset);
                let wall = accuracy::restitution_1d(&law, m, dt, integrator, DEFAULT_PHASES, onset);
                cells.push((pp, wall));
            }
            onset_rows.push((integrator, dt, cells));
        }
    }

    // 4. Stability limits.
    let elastic = CundallStrack {
        gamma_n: 0.0,
        ..law
    };
    let mut limits = Vec::new();
    for (lname, l) in [
        ("scene law (γ_n = 200 1/s)", law),
        ("elastic (γ_n = 0)", elastic),
    ] {
        for (integrator, _) in INTEGRATORS {
            let mut cells = Vec::new();
            for partner in [Partner::Disk, Partner::Plate] {
                let c = accuracy::stability_limit(integrator, &l, m, partner);
                let r = accuracy::resting_contact_limit(integrator, &l, m, partner);
                cells.push((c, r));
            }
            limits.push((lname, integrator, cells));
        }
    }
    eprintln!(
        "collisions, onset, limits: {:.1} s",
        t0.elapsed().as_secs_f64()
    );

    // 5. The scene, up to the breakdown (or dt = 2e-4 s, the sampling interval).
    let interval = 1.0 / (base.drive.frequency * SAMPLES_PER_CYCLE as f64);
    let mut scenes: Vec<SceneRow> = Vec::new();
    for (integrator, onset) in VARIANTS {
        for dt in ladder(interval) {
            let t = Instant::now();
            let row = run_scene(dt, integrator, onset, cycles);
            eprintln!(
                "scene {:<6} dt {dt:.3e}: {:.1} s wall, {:.2} wall-s per simulated s{}",
                label(integrator, onset),
                t.elapsed().as_secs_f64(),
                row.cost,
                row.failure
                    .as_ref()
                    .map_or(String::new(), |f| format!(": {f}"))
            );
            let broke = row.failure.is_some();
            scenes.push(row);
            if broke {
                break;
            }
        }
    }
    let reference = scenes
        .iter()
        .find(|r| r.integrator == Integrator::Gear5 && !r.onset && r.dt == REF_DT)
        .and_then(|r| r.obs)
        .expect("the reference run must succeed");
    // Run-to-run spread: the paper-dt run and replicas with dt·(1 + k·1e-7).
    let mut replica_obs: Vec<[Estimate; 4]> = scenes
        .iter()
        .filter(|r| r.integrator == Integrator::Gear5 && !r.onset && r.dt == REPLICA_DT)
        .filter_map(|r| r.obs)
        .collect();
    for k in 1..=REPLICAS {
        let dt = REPLICA_DT * (1.0 + k as f64 * 1e-7);
        let t = Instant::now();
        let r = run_scene(dt, Integrator::Gear5, false, cycles);
        eprintln!("replica {k} dt {dt:e}: {:.1} s", t.elapsed().as_secs_f64());
        replica_obs.extend(r.obs);
    }
    let spread: [Estimate; 4] = std::array::from_fn(|k| {
        let v: Vec<f64> = replica_obs.iter().map(|o| o[k].value).collect();
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        Estimate {
            value: mean,
            stderr: sd,
        }
    });
    let mean_se: [f64; 4] = std::array::from_fn(|k| {
        replica_obs.iter().map(|o| o[k].stderr).sum::<f64>() / replica_obs.len() as f64
    });
    // The packing: its smallest disks have the shortest contacts.
    let a_min = protocol::build(&base)
        .expect("insertion")
        .particles()
        .radius
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    let m_min = Disk {
        radius: a_min,
        density: disk.density,
    }
    .mass();

    // Tables.
    let z_of = |r: &SceneRow, k: usize| -> String {
        match &r.obs {
            Some(o) if !(r.integrator == Integrator::Gear5 && !r.onset && r.dt == REF_DT) => {
                format!(
                    "{:+.1}",
                    (o[k].value - reference[k].value)
                        / (std::f64::consts::SQRT_2 * spread[k].stderr)
                )
            }
            Some(_) => "ref".into(),
            None => "broke".into(),
        }
    };
    let _ = writeln!(
        md,
        "### Summary: error against cost\n\n\
         Restitution: worst |e − e_analytic| over {DEFAULT_PHASES} onset phases (pp = two mean \
         disks, wall = mean disk on a plate). Energy: mean |ΔE|/E left per collision by four \
         elastic frictionless disks (γ_n = 0, μ = 0). Scene: wall-clock (and on-CPU) seconds per \
         simulated second of the N = 100 paper scene; z = (value − reference)/(√2 σ_run) for \
         ȳ_exp, δy_exp, δp_o, p̄_o/(Mg/W) − 1 against Gear-5 at {REF_DT:e} s (σ_run: run-to-run \
         spread, see the scene table).\n"
    );
    let _ = writeln!(
        md,
        "| integrator | dt (s) | pp worst \\|Δe\\| | wall worst \\|Δe\\| | \\|ΔE\\|/E per collision | \
         scene wall (CPU) s per simulated s | z: ȳ_exp, δy_exp, δp_o, p̄_o |\n|---|---|---|---|---|---|---|"
    );
    for r in &rows {
        let scene = scenes.iter().find(|s| {
            s.integrator == r.integrator && s.onset == r.onset && (s.dt / r.dt - 1.0).abs() < 1e-9
        });
        let (cost, zs) = match scene {
            Some(s) => (
                format!("{:.2} ({:.2})", s.cost, s.cpu_cost),
                if s.obs.is_some() {
                    (0..4).map(|k| z_of(s, k)).collect::<Vec<_>>().join(", ")
                } else {
                    "broke down".into()
                },
            ),
            None => ("–".into(), "–".into()),
        };
        let energy = match &r.energy {
            Some(e) if e.ok() => sci(e.per_collision),
            Some(_) => "broke".into(),
            None => "–".into(),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {energy} | {cost} | {zs} |",
            label(r.integrator, r.onset),
            short_dt(r.dt),
            sci(r.pp.worst),
            sci(r.wall.worst)
        );
    }
    let _ = writeln!(md);
    let _ = writeln!(
        md,
        "### Collisions: restitution error over {DEFAULT_PHASES} onset phases, energy error \
         (γ_n = 0, μ = 0)\n"
    );
    let _ = writeln!(
        md,
        "| integrator | dt (s) | t_c/dt (pp, wall) | pp worst \\|Δe\\| | pp worst/(e γ_n dt) [model] | pp mean \\|Δe\\| | \
         pp mean Δe | wall worst \\|Δe\\| | wall worst/(e_w γ_n dt) [model] | wall mean \\|Δe\\| | wall mean Δe | \
         \\|ΔE\\|/E per collision | net ΔE/E per collision |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &rows {
        let (ea, en) = match &r.energy {
            Some(e) if e.ok() => (
                sci(e.per_collision),
                format!("{:+.2e}", e.net_per_collision),
            ),
            Some(_) => ("broke".into(), "broke".into()),
            None => ("–".into(), "–".into()),
        };
        let signed = |x: f64| {
            if x.is_finite() {
                format!("{x:+.2e}")
            } else {
                "broke".into()
            }
        };
        let _ = writeln!(
            md,
            "| {} | {} | {:.1}, {:.1} | {} | {:.2} [{:.2}] | {} | {} | {} | {:.2} [{:.2}] | {} | {} | {ea} | {en} |",
            label(r.integrator, r.onset),
            short_dt(r.dt),
            pp_truth.contact_time / r.dt,
            wall_truth.contact_time / r.dt,
            sci(r.pp.worst),
            r.pp.worst / (pp_truth.restitution * law.gamma_n * r.dt),
            accuracy::onset_error_model(&law, m / 2.0, r.dt, DEFAULT_PHASES).0
                / (pp_truth.restitution * law.gamma_n * r.dt),
            sci(r.pp.mean),
            signed(r.pp.bias),
            sci(r.wall.worst),
            r.wall.worst / (wall_truth.restitution * law.gamma_n * r.dt),
            accuracy::onset_error_model(&law, m, r.dt, DEFAULT_PHASES).0
                / (wall_truth.restitution * law.gamma_n * r.dt),
            sci(r.wall.mean),
            signed(r.wall.bias),
        );
    }
    let _ = writeln!(
        md,
        "\n[model]: the first-order onset model over the same {DEFAULT_PHASES} phases, f or 1 − f \
         with f = frac(t_c/dt) (`accuracy::onset_error_model`); the spring's kink adds \
         ~ω₀²dt/(8γ_n) of it (0.2 at 5e-6 s for the pair, growing ∝ dt). \"broke\": a collision did not complete (non-finite values, an overlap beyond half a \
         radius, or no separation); |Δe| > {NONSENSE} is nonsense. The ladder stops at the first \
         such dt beyond 4e-5 s (or beyond 4 t_c).\n"
    );

    // Orders.
    let _ = writeln!(
        md,
        "### Order of the restitution error (least-squares slope of log error against log dt, \
         dt = 2.5e-6 … 4e-5 s; 1.25e-6 s is left out because there t_c/dt of the pair is \
         within 0.05 of an integer, where the onset and separation errors cancel)\n"
    );
    let _ = writeln!(
        md,
        "| integrator | onset | pp worst | pp mean | wall worst | wall mean |\n|---|---|---|---|---|---|"
    );
    let fit = |pts: &[(f64, f64)]| {
        let (x, y): (Vec<f64>, Vec<f64>) = pts.iter().copied().unzip();
        format!("{:.2}", loglog_slope(&x, &y))
    };
    for (integrator, _) in INTEGRATORS {
        let small: Vec<&CollisionRow> = rows
            .iter()
            .filter(|r| {
                r.integrator == integrator
                    && !r.onset
                    && r.dt >= 2.5e-6 * 0.999
                    && r.dt <= 4e-5 * 1.001
            })
            .collect();
        let pick = |f: &dyn Fn(&CollisionRow) -> f64| -> Vec<(f64, f64)> {
            small.iter().map(|r| (r.dt, f(r))).collect()
        };
        let _ = writeln!(
            md,
            "| {} | engine | {} | {} | {} | {} |",
            name(integrator),
            fit(&pick(&|r| r.pp.worst)),
            fit(&pick(&|r| r.pp.mean)),
            fit(&pick(&|r| r.wall.worst)),
            fit(&pick(&|r| r.wall.mean)),
        );
        for (k, (_, oname)) in onsets.iter().enumerate().skip(1) {
            let pts =
                |f: &dyn Fn(&(accuracy::RestitutionError, accuracy::RestitutionError)) -> f64| {
                    onset_rows
                        .iter()
                        .filter(|(i, dt, _)| {
                            *i == integrator && *dt >= 2.5e-6 * 0.999 && *dt <= 4e-5 * 1.001
                        })
                        .map(|(_, dt, c)| (*dt, f(&c[k])))
                        .collect::<Vec<_>>()
                };
            let _ = writeln!(
                md,
                "| {} | {oname} (local loop) | {} | {} | {} | {} |",
                name(integrator),
                fit(&pts(&|c| c.0.worst)),
                fit(&pts(&|c| c.0.mean)),
                fit(&pts(&|c| c.1.worst)),
                fit(&pts(&|c| c.1.mean)),
            );
        }
    }

    let _ = writeln!(
        md,
        "\n### Contact-onset treatments (local 1D copy of the collision loop; the engine is \
         unchanged): worst \\|Δe\\| over {DEFAULT_PHASES} onset phases, pp / wall\n"
    );
    let mut head = "| integrator | dt (s) |".to_string();
    for (_, oname) in onsets {
        head += &format!(" {oname} |");
    }
    let _ = writeln!(md, "{head}\n|---|---|---|---|---|");
    for (integrator, dt, cells) in &onset_rows {
        let mut line = format!("| {} | {} |", name(*integrator), short_dt(*dt));
        for (pp, wall) in cells {
            line += &format!(" {} / {} |", sci(pp.worst), sci(wall.worst));
        }
        let _ = writeln!(md, "{line}");
    }

    let _ = writeln!(
        md,
        "\n### Stability limits dt_max / t_c (mean disk; t_c of each row's collision: pp {:.3e} s, \
         wall {:.3e} s with γ_n = 200 1/s, π/ω₀ = {:.3e} s and {:.3e} s elastic)\n\n\
         Repeated collisions: {} head-on collisions (g = 0) from three first onset phases; \
         bounded = no non-finite value or overlap beyond half a radius, every contact ends, every \
         collision's e ≤ 1 + {}, final speed ≤ initial. Resting contact: the body pressed on the \
         plate by gravity, oscillating at 2 % of its static overlap for 200 t_c; bounded = the \
         largest excursion over the last third at most twice that over the first third. Scan \
         from t_c/100 by ×1.1, then bisection to 10⁻⁴.\n",
        pp_truth.contact_time,
        wall_truth.contact_time,
        Collision::of(&elastic, m / 2.0).contact_time,
        Collision::of(&elastic, m).contact_time,
        accuracy::REPEATS,
        accuracy::RESTITUTION_SLACK
    );
    let _ = writeln!(
        md,
        "| law | integrator | repeated collisions pp | repeated collisions wall | resting contact pp | resting contact wall |\n|---|---|---|---|---|---|"
    );
    for (lname, integrator, cells) in &limits {
        let f = |l: &accuracy::StabilityLimit| format!("{:.3} ({:.2e} s)", l.ratio(), l.dt_max);
        let _ = writeln!(
            md,
            "| {lname} | {} | {} | {} | {} | {} |",
            name(*integrator),
            f(&cells[0].0),
            f(&cells[1].0),
            f(&cells[0].1),
            f(&cells[1].1)
        );
    }

    let _ = writeln!(
        md,
        "\nThe packing's smallest disk: a_min = {a_min:.4} cm; its contacts are the shortest \
         (pair of two: t_c = {:.3e} s; with the plate: {:.3e} s), so the resting-contact limits \
         above predict the scene to break down beyond dt ≈ {:.2e} s (Gear-5) and {:.2e} s \
         (Verlet) (the smaller of the pp and wall values, scaled to a_min).",
        Collision::of(&law, m_min / 2.0).contact_time,
        Collision::of(&law, m_min).contact_time,
        resting_scaled(&limits, Integrator::Gear5, &law, m_min),
        resting_scaled(&limits, Integrator::VelocityVerlet, &law, m_min),
    );
    let _ = writeln!(
        md,
        "\n### The scene: `configs/lee_A0.01_f100.toml`, relaxation {RELAX_TIME} s, {WARMUP} warm-up + \
         {cycles} measured cycles, {SAMPLES_PER_CYCLE} samples per cycle, seed {}\n\n\
         ± = block-jackknife standard error within the run ({BLOCKS} blocks of {} cycles). \
         [z] = (value − reference)/(√2 σ_run), against Gear-5 at dt = {REF_DT:e} s, where σ_run \
         is the run-to-run spread (last row): the standard deviation over {} runs of Gear-5 at \
         dt = {REPLICA_DT:e} s whose dt differ by k·10⁻⁷ (relative) — the same packing at \
         insertion, no discretisation difference, only chaotic divergence.\n",
        base.run.seed,
        cycles / BLOCKS as u64,
        replica_obs.len()
    );
    let _ = writeln!(
        md,
        "| integrator | dt (s) | wall s per simulated s | CPU s per simulated s | ȳ_exp (10⁻³ cm) | δy_exp (10⁻³ cm) | δp_o (dyn/cm) | p̄_o/(Mg/W) − 1 (10⁻³) |\n|---|---|---|---|---|---|---|---|"
    );
    let scales = [(1e3, 3), (1e3, 3), (1.0, 1), (1e3, 2)];
    for r in &scenes {
        let cells = match (&r.obs, &r.failure) {
            (Some(o), _) => (0..4)
                .map(|k| {
                    let z = if r.integrator == Integrator::Gear5 && !r.onset && r.dt == REF_DT {
                        " [ref]".to_string()
                    } else {
                        let d = o[k].value - reference[k].value;
                        format!(
                            " [{:+.1}]",
                            d / (std::f64::consts::SQRT_2 * spread[k].stderr)
                        )
                    };
                    format!("{}{z}", est(&o[k], scales[k].0, scales[k].1))
                })
                .collect::<Vec<_>>()
                .join(" | "),
            (None, Some(f)) => format!("broke: {f} | | |"),
            (None, None) => "| | |".into(),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {:.2} | {:.2} | {cells} |",
            label(r.integrator, r.onset),
            short_dt(r.dt),
            r.cost,
            r.cpu_cost
        );
    }
    let spread_cells = (0..4)
        .map(|k| {
            format!(
                "{} (σ_run / mean SE = {:.1})",
                est(&spread[k], scales[k].0, scales[k].1),
                spread[k].stderr / mean_se[k]
            )
        })
        .collect::<Vec<_>>()
        .join(" | ");
    let _ = writeln!(
        md,
        "| run-to-run: mean ± σ_run over {} runs | {REPLICA_DT:e} | | | {spread_cells} |",
        replica_obs.len()
    );
    let _ = writeln!(
        md,
        "\nWall time: the whole protocol after insertion (relaxation included; up to the \
         breakdown for a run that broke down) over the physical time simulated, one core; CPU: the \
         bench thread's on-CPU time over the same span (the difference is time other processes \
         held the core). Load average at the end: {}. Total bench time {:.0} s.",
        loadavg(),
        t0.elapsed().as_secs_f64()
    );

    println!("{md}");
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/results");
    std::fs::create_dir_all(&dir).expect("results folder");
    let png = dir.join("accuracy.png");
    plot(&png, &rows, &scenes).expect("plot");
    eprintln!("wrote {}", png.display());
}

/// (law, integrator, [(repeated collisions, resting contact); pp, wall]).
type LimitRow = (
    &'static str,
    Integrator,
    Vec<(accuracy::StabilityLimit, accuracy::StabilityLimit)>,
);

/// (cost in wall s per simulated s, worst restitution error, dt in s, the scene broke down).
type PlotPoint = (f64, f64, f64, bool);

/// The resting-contact limit for a disk of mass `m` (g): the smaller of the pp and wall limits of
/// `integrator` under the scene law, in units of t_c, times the t_c of that disk's collisions.
fn resting_scaled(limits: &[LimitRow], integrator: Integrator, law: &CundallStrack, m: f64) -> f64 {
    let cells = &limits
        .iter()
        .find(|(_, i, _)| *i == integrator)
        .expect("scene law first")
        .2;
    let pp = cells[0].1.ratio() * Collision::of(law, m / 2.0).contact_time;
    let wall = cells[1].1.ratio() * Collision::of(law, m).contact_time;
    pp.min(wall)
}

/// Error against cost: x = wall seconds per simulated second of the scene at that dt, y = worst
/// restitution error (the larger of pp and wall), one line per integrator, points labelled by dt.
fn plot(
    path: &std::path::Path,
    rows: &[CollisionRow],
    scenes: &[SceneRow],
) -> Result<(), Box<dyn std::error::Error>> {
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
        .map_err(|_| "cannot load the embedded font")?;
    let mut series: Vec<((Integrator, bool), Vec<PlotPoint>)> = Vec::new();
    for (integrator, onset) in VARIANTS {
        let mut pts = Vec::new();
        for r in rows
            .iter()
            .filter(|r| r.integrator == integrator && r.onset == onset)
        {
            let worst = r.worst();
            if !(worst.is_finite() && worst > 0.0) {
                continue;
            }
            if let Some(s) = scenes.iter().find(|s| {
                s.integrator == integrator && s.onset == onset && (s.dt / r.dt - 1.0).abs() < 1e-9
            }) {
                // On-CPU time where available: on a shared machine the wall time also counts
                // the other processes' turns on the core.
                let cost = if s.cpu_cost.is_finite() && s.cpu_cost > 0.0 {
                    s.cpu_cost
                } else {
                    s.cost
                };
                if cost.is_finite() && cost > 0.0 {
                    pts.push((cost, worst, r.dt, s.failure.is_some()));
                }
            }
        }
        series.push(((integrator, onset), pts));
    }
    let all: Vec<&(f64, f64, f64, bool)> = series.iter().flat_map(|s| s.1.iter()).collect();
    let (xmin, xmax) = all.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| {
        (a.min(p.0), b.max(p.0))
    });
    let (ymin, ymax) = all.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| {
        (a.min(p.1), b.max(p.1))
    });
    let root = BitMapBackend::new(path, (1100, 760)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Restitution error against cost (N = 100 paper scene, one core)",
            ("sans-serif", 26),
        )
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(
            (xmin / 2.0..xmax * 2.0).log_scale(),
            (ymin / 3.0..ymax * 3.0).log_scale(),
        )?;
    chart
        .configure_mesh()
        .x_desc("on-CPU seconds per simulated second (s/s; wall-clock where unavailable)")
        .y_desc("worst |e − e_analytic| over 20 onset phases (max of pp, wall)")
        .axis_desc_style(("sans-serif", 20))
        .label_style(("sans-serif", 16))
        .x_labels(12)
        .y_labels(12)
        .x_label_formatter(&|x| format!("{x:.1}"))
        .y_label_formatter(&|y| format!("{y:.0e}"))
        .draw()?;
    let colors = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
    ];
    for (((integrator, onset), pts), color) in series.iter().zip(colors) {
        let line: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.1)).collect();
        chart
            .draw_series(LineSeries::new(line.clone(), color.stroke_width(2)))?
            .label(label(*integrator, *onset))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(2))
            });
        chart.draw_series(pts.iter().map(|p| {
            let style = if p.3 {
                color.stroke_width(2)
            } else {
                color.filled()
            };
            EmptyElement::at((p.0, p.1))
                + Circle::new((0, 0), 5, style)
                + Text::new(
                    format!(
                        "{}{}",
                        short_dt(p.2),
                        if p.3 { " (scene broke)" } else { "" }
                    ),
                    if *integrator == Integrator::Gear5 {
                        (8, -20)
                    } else {
                        (-8, 8)
                    },
                    ("sans-serif", 14).into_font().color(&color).pos(
                        if *integrator == Integrator::Gear5 {
                            Pos::new(HPos::Left, VPos::Top)
                        } else {
                            Pos::new(HPos::Right, VPos::Top)
                        },
                    ),
                )
        }))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 18))
        .draw()?;
    root.present()?;
    Ok(())
}
