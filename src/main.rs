//! `grainbox`: the command-line interface, a thin layer over the library.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use grainbox::io::publish::{self, OutputLock};
use grainbox::io::runfile::{RunFile, Status};
use grainbox::io::writer::H5Writer;
use grainbox::run::protocol::{self, Phase, Progress};
use grainbox::run::{checkpoint, lifecycle};
use grainbox::scene::config::{self, DtRule, Scene};
use grainbox::study::analysis::run::RunAnalysis;
use grainbox::study::compare;
use grainbox::study::figures;
use grainbox::study::sweep;
use grainbox::study::timestep;

#[derive(Parser)]
#[command(
    name = "grainbox",
    version = long_version(),
    about = "2D granular DEM of a vertically vibrated box (J. Lee 1997), CGS units"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// `--version`: the crate version and the git revision every run file stores (`git_rev`).
fn long_version() -> &'static str {
    let v = format!(
        "{} (git {})",
        grainbox::VERSION,
        grainbox::GIT_REV.unwrap_or("unknown")
    );
    // Built once per process, for clap's `&'static str`.
    Box::leak(v.into_boxed_str())
}

#[derive(clap::Args)]
struct SceneArgs {
    /// Scene description (TOML).
    config: PathBuf,
    /// Override a key by its dotted path, e.g. --set drive.amplitude=0.03 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a scene and print the numbers to check before spending CPU.
    Check {
        #[command(flatten)]
        scene: SceneArgs,
        /// Relative accuracy asked of the step (sets run.tolerance): print the largest dt at
        /// which each collision of docs/physics.md §9.4 meets TOL, and the step "auto" takes.
        #[arg(long, value_name = "TOL")]
        tolerance: Option<f64>,
        /// Print only the warnings (and errors).
        #[arg(short, long)]
        quiet: bool,
    },
    /// Run the protocol (insert, relax, warm up, measure) and write the HDF5 file.
    Run {
        #[command(flatten)]
        scene: SceneArgs,
        /// Output file (overrides output.path).
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// No progress bar.
        #[arg(short, long)]
        quiet: bool,
        /// Print where a step's time goes (predict / neighbours / forces / correct / observe); the
        /// steps are then taken one by one, without the fused corrector-predictor of a normal
        /// run (the same results, a few per cent slower at large N).
        #[arg(long)]
        profile: bool,
        /// Continue from the checkpoint `<output>.ckpt` of an interrupted run (same config and
        /// --set values); the result is bit-identical to an uninterrupted run.
        #[arg(long)]
        resume: bool,
        /// Regenerate a stored reference run: write CONFIG's `.h5` next to it
        /// (tests/reference/X.toml → tests/reference/X.h5). A deliberate, reviewed act.
        #[arg(long, conflicts_with = "out")]
        update_reference: bool,
    },
    /// Analyse a run file: print measurements beside the kinetic theory; store /analysis in it.
    Analyze {
        /// A grainbox run file (.h5).
        file: PathBuf,
        /// Change a kinetic-theory constant for this analysis, e.g. --set theory.q=1.2
        /// (repeatable; theory.* only).
        #[arg(long = "set", value_name = "theory.KEY=VALUE")]
        sets: Vec<String>,
        /// Print no table (warnings and errors still go to stderr).
        #[arg(short, long)]
        quiet: bool,
    },
    /// Draw the paper's figures: Figs. 2-6 of one run file, or Fig. 1 over a directory of runs.
    Plot {
        /// A grainbox run file, or a directory of them (.h5; other files are ignored).
        path: PathBuf,
        /// Directory for the PNG files and index.html (`--out` is an old spelling).
        #[arg(
            short,
            long = "out-dir",
            alias = "out",
            value_name = "DIR",
            default_value = "figs"
        )]
        out: PathBuf,
        /// Change a kinetic-theory constant for the figures of one run file, e.g. --set
        /// theory.q=1.2 (repeatable; theory.* only).
        #[arg(long = "set", value_name = "theory.KEY=VALUE")]
        sets: Vec<String>,
        /// Print nothing but warnings and errors.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Write a run file's particle snapshots (output.snapshot_every) for other programs: one
    /// file per frame, DIR/<run>_00000.<ext> (xyz: OVITO, ASE; lammps-dump: LAMMPS, OVITO;
    /// vtk: ParaView). Units cm, s, cm/s, rad/s.
    Export {
        /// A grainbox run file with snapshots (.h5).
        file: PathBuf,
        /// xyz (extended XYZ), lammps-dump (ITEM: ATOMS id radius x y vx vy omegaz) or vtk
        /// (legacy polydata).
        #[arg(long, value_name = "FORMAT")]
        format: grainbox::io::export::Format,
        /// Directory for the frame files, created if missing (`--out` is an old spelling).
        #[arg(short, long = "out-dir", alias = "out", value_name = "DIR")]
        out: PathBuf,
        /// Frames to write, as a Python slice start:stop:step or one index (default: all).
        #[arg(long, value_name = "a:b:c")]
        frames: Option<grainbox::io::frames::FrameRange>,
        /// No progress bar.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Film a run file's particle snapshots (output.snapshot_every): the disks to scale in the
    /// lab frame with both plates, the periodic wrap, a colour bar, time and drive phase.
    Movie {
        /// A grainbox run file with snapshots (.h5).
        file: PathBuf,
        /// The film: NAME.gif (encoded here) or NAME.mp4 (needs ffmpeg).
        #[arg(short, long, value_name = "FILE")]
        out: PathBuf,
        /// What the colour shows: speed (cm/s), spin (rad/s), temperature (|v - u|^2 about the
        /// strip's mean velocity, cm^2/s^2) or none.
        #[arg(long = "color", alias = "colour", default_value = "speed")]
        colour: grainbox::study::movie::Colour,
        /// Frames per second of the film.
        #[arg(long, default_value_t = 20.0)]
        fps: f64,
        /// Frames to film, as a Python slice start:stop:step or one index (default: all).
        #[arg(long, value_name = "a:b:c")]
        frames: Option<grainbox::io::frames::FrameRange>,
        /// Largest view, WIDTHxHEIGHT pixels (the box is drawn to scale inside it).
        #[arg(long, value_name = "WxH", default_value = "960x720", value_parser = parse_size)]
        size: (u32, u32),
        /// No progress bar.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Run a parameter sweep (resumable; --shard for job arrays), or emit a Slurm script, or
    /// collect the summary tables.
    Sweep(SweepArgs),
    /// The paper in one command: the Fig. 1 sweep and the single runs behind Figs. 2-6, their
    /// analysis and figures, and OUT/index.html with a validation table (resumable).
    Reproduce {
        /// Paper file (TOML: fig1 = sweep file, runs = sweep file of the single runs).
        paper: PathBuf,
        /// Report directory (`--out` is an old spelling).
        #[arg(
            short,
            long = "out-dir",
            alias = "out",
            value_name = "DIR",
            default_value = "report"
        )]
        out: PathBuf,
        /// Runs at once (default: all cores).
        #[arg(short, long)]
        jobs: Option<usize>,
        /// No progress bar.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Compare two runs: sample by sample within a tolerance, and summary statistics within
    /// their statistical error. "Same run?" is the default; "same physics?" is --statistical
    /// (same scene and seed, another build). Exit 0 agree, 1 differ (with a table), 2 unusable
    /// input.
    Compare {
        /// Reference run (HDF5).
        a: PathBuf,
        /// Run to check (HDF5).
        b: PathBuf,
        /// Sample-by-sample tolerance, relative to each series' RMS (`--tolerance` is an old
        /// spelling; `check --tolerance` is the step's accuracy, a different thing).
        #[arg(
            long = "sample-tolerance",
            alias = "tolerance",
            value_name = "REL",
            default_value = "1e-9"
        )]
        tolerance: f64,
        /// Statistics agree within this many combined standard errors.
        #[arg(long, default_value_t = 5.0)]
        sigmas: f64,
        /// Only the statistical comparison: "same physics?" for builds that change round-off
        /// (y_exp, V_y, τ, p_o/(Mg/W): quantities comparable across packings).
        #[arg(long)]
        statistical: bool,
        /// Print every compared quantity, not only those that differ.
        #[arg(long)]
        all: bool,
        /// Print nothing: the exit code answers (0 agree, 1 differ, 2 unusable input).
        #[arg(short, long, conflicts_with = "all")]
        quiet: bool,
    },
}

#[derive(clap::Args)]
struct SweepArgs {
    /// Sweep file (TOML: base, [grid], [[points]], [slurm], out).
    file: PathBuf,
    /// Runs at once (default: all cores).
    #[arg(short, long)]
    jobs: Option<usize>,
    /// Only the points with index ≡ i (mod n); i from 0 (i = n also means 0, for 1-based arrays).
    #[arg(long, value_name = "i/n")]
    shard: Option<grainbox::study::sweep::Shard>,
    /// Rerun points whose file is complete (the old file is replaced only when the new one is).
    #[arg(long)]
    force: bool,
    /// Output directory, overriding the sweep file's `out` (`--out` is an old spelling).
    #[arg(short, long = "out-dir", alias = "out", value_name = "DIR")]
    out: Option<PathBuf>,
    /// Override a scene key for every point (repeatable; not a key the sweep varies), e.g.
    /// --set run.integrator='"verlet"'. Written into the Slurm script with --emit-slurm.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Print an sbatch job-array script for the sweep on stdout instead of running.
    #[arg(long, conflicts_with_all = ["summary", "list"])]
    emit_slurm: bool,
    /// Collect the completed runs into summary.csv, summary_mean.csv and summary.h5.
    #[arg(long, conflicts_with = "list")]
    summary: bool,
    /// List the points (index, name, file, status) instead of running.
    #[arg(long)]
    list: bool,
    /// No progress bar.
    #[arg(short, long)]
    quiet: bool,
}

/// Exit code for bad input (config, usage).
const EXIT_INPUT: u8 = 2;
/// Exit code for a failure while running (output, I/O).
const EXIT_RUNTIME: u8 = 1;

fn load(args: &SceneArgs) -> Result<Scene, ExitCode> {
    load_with_choice(args).map(|(s, _)| s)
}

/// The scene, its `run.dt = "auto"` chosen (docs/physics.md §9.4), and the choice if made.
fn load_with_choice(args: &SceneArgs) -> Result<(Scene, Option<timestep::Choice>), ExitCode> {
    let bad = |e: String| {
        eprintln!("grainbox: {e}");
        ExitCode::from(EXIT_INPUT)
    };
    let scene = Scene::load(&args.config, &args.sets).map_err(|e| bad(e.to_string()))?;
    timestep::resolve(scene).map_err(bad)
}

fn check(scene: &Scene, choice: Option<timestep::Choice>, quiet: bool) {
    // With --quiet only the warnings are printed.
    macro_rules! say {
        ($($t:tt)*) => {
            if !quiet {
                println!($($t)*);
            }
        };
    }
    let d = protocol::derive(scene);
    let c = &scene.contact;
    say!("scene                      {}", scene.output.path.display());
    say!("N                          {}", d.count);
    for s in &scene.particles.species {
        let r = &s.radius;
        let radius = if r.std == 0.0 && r.min == r.max {
            format!("a = {} cm", r.mean)
        } else {
            format!("a ~ N({}, {}) in [{}, {}] cm", r.mean, r.std, r.min, r.max)
        };
        say!(
            "species {:<18} {} disks, rho = {} g/cm^2, {radius}",
            s.name,
            s.count,
            s.density
        );
    }
    say!(
        "total mass M               {:.6e} g   (expected N rho pi <a^2> = {:.6e} g)",
        d.seeded_mass,
        d.total_mass
    );
    say!(
        "weight per width Mg/W      {:.4} dyn/cm",
        d.weight_per_width
    );
    say!("box                        {}", scene.geometry.describe());
    if protocol::poured(scene) {
        let p = &scene.particles;
        let need = grainbox::scene::preflight::insertion_height(
            p.count,
            &p.radius,
            scene.geometry.width,
            scene.drive.amplitude,
        );
        say!(
            "insertion                  poured: the lid is below the {need:.4} cm the random insertion needs, so the disks fall under a raised lid, which closes at box.height once they are at rest"
        );
    }
    say!("drive                      {}", scene.drive.describe());
    let sine = scene.drive.is_sine();
    let (gamma, v_w) = if sine {
        ("Gamma = A w^2/g           ", "v_w = 2 pi A f            ")
    } else {
        ("Gamma = max|a_b|/g        ", "v_w = max|v_b|            ")
    };
    if d.gamma.is_finite() {
        say!("{gamma} {:.4}", d.gamma);
    } else {
        say!("{gamma} undefined (box.gravity = 0)");
    }
    say!("{v_w} {:.4} cm/s", d.v_w);
    let (linear, (k_unit, g_unit)) = (d.linear, d.units);
    say!("contact.law                {}", d.law);
    say!(
        "k_n, k_s, gamma_n, mu      {:e} {k_unit}, {:e} {k_unit}, {} {g_unit}, {}",
        c.k_n,
        c.k_s,
        c.gamma_n,
        c.mu
    );
    let w = &scene.wall;
    if w != c {
        say!(
            "contact.wall k_n, k_s, gamma_n, mu {:e} {k_unit}, {:e} {k_unit}, {} {g_unit}, {}   (the plates')",
            w.k_n,
            w.k_s,
            w.gamma_n,
            w.mu
        );
    }
    let at = if linear {
        String::new()
    } else {
        format!(", at impact speed {:.4} cm/s", d.impact_speed)
    };
    say!(
        "particle-particle t_c, e   {:.4e} s, {:.5}   (mean disk, m_e = m/2{at})",
        d.pp.contact_time,
        d.pp.restitution
    );
    say!(
        "particle-wall     t_c, e_w {:.4e} s, {:.5}   (mean disk, m_e = m{at})",
        d.pw.contact_time,
        d.pw.restitution
    );
    say!(
        "steps per contact t_c/dt   {:.1}   (shortest contact of the smallest disks: {:.1})",
        d.steps_per_contact,
        d.steps_per_contact_min
    );
    let auto = matches!(scene.run.dt_rule, DtRule::Chosen);
    if !linear {
        let limit = scene.dt_limit();
        say!(
            "stability limit            {:.3e} s   ({} t_c of the stiffest moment of {} of the smallest radius at {} x the impact speed)",
            limit.dt_max,
            limit.ratio,
            limit.partner,
            grainbox::scene::preflight::LARGEST_IMPACT
        );
        say!(
            "run.dt                     {:e} s   (run.tolerance's step scan: cundall-strack only)",
            scene.run.dt
        );
        finish_check(scene, &d, quiet);
        return;
    }
    let choice = choice.unwrap_or_else(|| timestep::choose(scene));
    say!(
        "step for run.tolerance = {:e} ({:?}; largest dt meeting each, s):",
        choice.tolerance,
        scene.run.integrator
    );
    for l in &choice.limits {
        let dt =
            l.dt.map_or("not met at the smallest step tried".into(), |dt| {
                format!("{dt:.3e}")
            });
        say!("  {:<48} {dt}", l.what);
    }
    say!(
        "  {:<48} {:.3e}",
        format!("stability ({} of the limit)", config::AUTO_STABILITY_MARGIN),
        choice.stability
    );
    if auto {
        say!(
            "run.dt = \"auto\"          {:.4e} s, set by {}",
            scene.run.dt,
            choice.binding()
        );
    } else {
        let verdict = if scene.run.dt <= choice.dt / timestep::TOLERANCE_MARGIN {
            "meets"
        } else {
            "does not meet"
        };
        let auto = if choice.dt > 0.0 {
            format!(
                "\"auto\" would take {:.4e} s, set by {}",
                choice.dt,
                choice.binding()
            )
        } else {
            let missed = choice.limits.iter().find(|l| l.dt.is_none());
            format!(
                "\"auto\" finds no step: {} is not met at the smallest step tried",
                missed.map_or("a limit".into(), |l| l.what.clone())
            )
        };
        say!(
            "run.dt                     {:e} s {verdict} run.tolerance = {:e} ({auto})",
            scene.run.dt,
            choice.tolerance,
        );
    }
    finish_check(scene, &d, quiet);
}

/// The end of `check`: steps, snapshots' size and the warnings.
fn finish_check(scene: &Scene, d: &protocol::Derived, quiet: bool) {
    macro_rules! say {
        ($($t:tt)*) => {
            if !quiet {
                println!($($t)*);
            }
        };
    }
    say!("total steps                {}", d.total_steps);
    let snaps = &scene.output.snapshots;
    if snaps.on() {
        let total = (scene.run.warmup_cycles + scene.run.measure_cycles) as f64;
        let frames = snaps.max_frames(total);
        say!(
            "snapshots                  {frames} frames (every {} cycles), {:.3e} bytes in the file",
            snaps.every,
            frames as f64 * d.count as f64 * grainbox::scene::preflight::BYTES_PER_FRAME_DISK
        );
    }
    for w in &d.warnings {
        println!("warning: {w}");
    }
}

struct Bar {
    bar: ProgressBar,
}

impl Progress for Bar {
    fn phase(&mut self, phase: Phase, total: u64) {
        self.bar.set_length(total);
        self.bar.set_position(0);
        self.bar.reset_eta();
        let unit = if matches!(phase, Phase::Pour | Phase::Relax) {
            "steps"
        } else {
            "cycles"
        };
        self.bar.set_message(format!("{:<8} {unit}", phase.name()));
    }
    fn advance(&mut self, done: u64) {
        self.bar.set_position(done);
    }
}

/// The command line to continue an interrupted run: this one, with `--resume`.
fn resume_command() -> String {
    let mut args: Vec<String> = std::env::args()
        .map(|a| {
            if a.is_empty() || a.contains(|c: char| c.is_whitespace() || "'\"$\\`".contains(c)) {
                format!("'{}'", a.replace('\'', "'\\''"))
            } else {
                a
            }
        })
        .collect();
    if !args.iter().any(|a| a == "--resume") {
        args.push("--resume".into());
    }
    args.join(" ")
}

/// Make sure the output can be written before any work: create missing directories (and say
/// so), take the output's lock (a second writer is refused here, before anything is touched),
/// and check that the checkpoint can be written, rather than finding out at the first
/// checkpoint, minutes in.
fn prepare_output(path: &Path, ckpt: &Path) -> Result<OutputLock, (u8, String)> {
    let runtime = |e: String| (EXIT_RUNTIME, e);
    if publish::ensure_parent(path)
        .map_err(|e| runtime(format!("output.path = {}: {e}", path.display())))?
    {
        if let Some(dir) = path.parent() {
            eprintln!("grainbox: created output directory {}", dir.display());
        }
    }
    let lock = OutputLock::acquire(path).map_err(|e| match e {
        publish::LockError::Held { .. } => (EXIT_INPUT, e.to_string()),
        e => runtime(e.to_string()),
    })?;
    if ckpt.exists() && !ckpt.is_file() {
        return Err(runtime(format!(
            "{}: the checkpoint path is not a regular file",
            ckpt.display()
        )));
    }
    let probe = publish::with_suffix(ckpt, ".tmp");
    std::fs::File::create(&probe)
        .and_then(|_| std::fs::remove_file(&probe))
        .map_err(|e| {
            runtime(format!(
                "{}: the checkpoint cannot be written: {e}",
                probe.display()
            ))
        })?;
    Ok(lock)
}

/// Run `f` on a thread of a rayon pool of the default size (`RAYON_NUM_THREADS`, else all cores).
/// A step's parallel loops then start on a thread of their own pool, which takes part in them;
/// started from the main thread instead, each loop would be handed to the pool's (often
/// sleeping) threads while the main thread waits — measured at N = 10⁴ on 2 cores: the
/// relaxation took 6.0 s with 2 threads against 5.9 s with one (BENCHMARKS.md, "Two cores").
fn on_pool<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    match rayon::ThreadPoolBuilder::new().build() {
        Ok(pool) => pool.install(f),
        Err(_) => f(), // no threads to be had: run here, serially
    }
}

fn run(scene: Scene, quiet: bool, profile: bool, resume: bool) -> ExitCode {
    // What `check` warns about (an under-resolved contact, say) is said before the run too.
    for w in &protocol::derive(&scene).warnings {
        eprintln!("grainbox: warning: {w}");
    }
    let path = scene.output.path.clone();
    let ckpt = checkpoint::path_for(&path);
    // Held to the end of the run: no other run, resume or sweep writes this output meanwhile.
    let _lock = match prepare_output(&path, &ckpt) {
        Ok(l) => l,
        Err((code, e)) => {
            eprintln!("grainbox: {e}");
            return ExitCode::from(code);
        }
    };
    let start = match lifecycle::start(&scene, &ckpt, resume) {
        Ok((start, note)) => {
            let nothing_left = resume
                && matches!(start, lifecycle::Start::Fresh)
                && matches!(RunFile::status(&path), Status::Complete(_));
            if nothing_left {
                eprintln!(
                    "grainbox: {} is complete and has no checkpoint: nothing to resume",
                    path.display()
                );
                return ExitCode::SUCCESS;
            }
            if let Some(note) = note {
                eprintln!("grainbox: {note}");
            }
            start
        }
        Err(e) => {
            eprintln!("grainbox: cannot resume: {e}");
            return ExitCode::from(EXIT_INPUT);
        }
    };
    // The in-progress file is created before the insertion, so that an unwritable path is
    // reported before any work; a bed that cannot be inserted is bad input and leaves no file
    // behind. A complete file already at the path stays as it is until the new one is complete.
    let mut writer = match H5Writer::create(&path, &scene) {
        Ok(w) => w,
        Err(e) => {
            eprintln!("grainbox: {e}");
            return ExitCode::from(EXIT_RUNTIME);
        }
    };
    let bar = ProgressBar::new(1);
    if quiet {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template(
            "{msg} [{bar:40}] {pos}/{len} elapsed {elapsed_precise} eta {eta_precise}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    let mut progress = Bar { bar };
    let stop = lifecycle::stop_on_signals();
    let result = lifecycle::drive(
        &scene,
        start,
        &ckpt,
        &mut writer,
        &mut progress,
        &stop,
        profile,
    );
    let (outcome, wall) = match result {
        Ok(f) => (f.outcome, f.wall_seconds),
        Err(lifecycle::Ended::Build(e)) => {
            progress.bar.abandon();
            let part = writer.path().to_path_buf();
            let _ = writer.abort(&e.to_string());
            let _ = std::fs::remove_file(&part);
            if let protocol::RunError::Interrupted { .. } = e {
                // Before the run began (the pour): there is nothing to resume.
                eprintln!(
                    "grainbox: {}: {e} (nothing written; run again to start over)",
                    path.display()
                );
                return ExitCode::from(lifecycle::EXIT_INTERRUPTED as u8);
            }
            eprintln!("grainbox: {}: {e}", path.display());
            return ExitCode::from(EXIT_INPUT);
        }
        Err(lifecycle::Ended::Run(e)) => {
            progress.bar.abandon();
            let msg = e.to_string();
            let part = writer.path().to_path_buf();
            let line = writer.abort(&msg);
            if let protocol::RunError::Interrupted { .. } = e {
                eprintln!(
                    "grainbox: {msg}: checkpoint {} written; {} keeps the samples up to here \
                     (complete = false). Resume with: {}",
                    ckpt.display(),
                    part.display(),
                    resume_command()
                );
                return ExitCode::from(lifecycle::EXIT_INTERRUPTED as u8);
            }
            let hint = if ckpt.exists() {
                format!(
                    "; the last checkpoint {} is kept: once the cause is fixed, {}",
                    ckpt.display(),
                    resume_command()
                )
            } else {
                String::new()
            };
            eprintln!("grainbox: {line}{hint}");
            return ExitCode::from(EXIT_RUNTIME);
        }
    };
    progress.bar.finish_and_clear();
    let phase_edges = outcome.fields.phase_edges();
    if let Err(e) = writer.finish(
        &outcome.field_values,
        &outcome.fields.bins,
        &phase_edges,
        &outcome.summary,
        outcome.steps,
        wall,
    ) {
        eprintln!("grainbox: {e}");
        return ExitCode::from(EXIT_RUNTIME);
    }
    // The run is complete: its checkpoint has nothing left to offer.
    let _ = std::fs::remove_file(&ckpt);
    let s = &outcome.summary;
    println!("wrote {}", path.display());
    if let Some(dest) = &scene.output.final_state {
        let comment = format!(
            "final state of {} at t = {} s, step {} (cm, cm/s, rad/s)",
            path.display(),
            outcome.sim.time(),
            outcome.sim.steps()
        );
        let text = grainbox::scene::initial::to_csv(&protocol::final_state(&outcome.sim), &comment);
        if let Err(e) = grainbox::io::publish::write_whole(dest, text.as_bytes()) {
            eprintln!(
                "grainbox: output.final_state: {e} ({} is complete)",
                path.display()
            );
            return ExitCode::from(EXIT_RUNTIME);
        }
        println!("wrote {}", dest.display());
    }
    println!(
        "steps {}  wall {:.2} s  ({:.3e} particle-steps/s)",
        outcome.steps,
        wall,
        outcome.steps as f64 * scene.particles.count as f64 / wall
    );
    for (name, ph) in ["relax", "warm-up", "measure"].iter().zip(&outcome.phases) {
        let rate = if ph.seconds > 0.0 {
            ph.steps as f64 * scene.particles.count as f64 / ph.seconds
        } else {
            0.0
        };
        println!(
            "phase {name:<8} {:>10} steps {:>9.3} s  {rate:.3e} particle-steps/s",
            ph.steps, ph.seconds
        );
    }
    println!(
        "y_rest {:.5} cm  M {:.5e} g  Mg/W {:.3} dyn/cm  Gamma {:.3}",
        s.y_rest, s.total_mass, s.weight_per_width, s.gamma
    );
    if let Some(parts) = outcome.time_by_section() {
        let steps = outcome.steps.max(1) as f64;
        let total: f64 = parts.iter().map(|(_, s)| s).sum();
        println!("profile (whole run, {} steps):", outcome.steps);
        for (name, sec) in parts {
            println!(
                "  {name:<15} {sec:>9.3} s  {:>7.3} us/step  {:>5.1} %",
                sec / steps * 1e6,
                100.0 * sec / total
            );
        }
    }
    for (name, mean, std) in &s.stats {
        println!("{name:<9} mean {mean:>12.5e}  fluctuation {std:>12.5e}");
    }
    ExitCode::SUCCESS
}

/// Read and analyse one run file; bad input ends with a one-line error and exit 2.
fn analyse_file(file: &std::path::Path, sets: &[String]) -> Result<RunAnalysis, ExitCode> {
    let mut run = RunFile::open(file).map_err(|e| {
        eprintln!("grainbox: {e}");
        ExitCode::from(EXIT_INPUT)
    })?;
    run.set_theory(sets).map_err(|e| {
        eprintln!("grainbox: {e}");
        ExitCode::from(EXIT_INPUT)
    })?;
    for note in run.notes() {
        eprintln!("grainbox: {note}");
    }
    if !run.complete {
        eprintln!(
            "grainbox: {}: complete = false (the run did not finish{}): analysing the {} samples stored",
            file.display(),
            run.error
                .as_ref()
                .map(|e| format!(": {e}"))
                .unwrap_or_default(),
            run.series.t.len()
        );
    }
    RunAnalysis::compute(&run).map_err(|e| {
        eprintln!("grainbox: {e}");
        ExitCode::from(EXIT_INPUT)
    })
}

fn analyze(file: &std::path::Path, sets: &[String], quiet: bool) -> ExitCode {
    let a = match analyse_file(file, sets) {
        Ok(a) => a,
        Err(code) => return code,
    };
    if !quiet {
        println!("{}", file.display());
        print!("{}", a.table());
    }
    match grainbox::io::writer::write_analysis(file, &a.record()) {
        Ok(()) if quiet => {}
        Ok(()) => println!("wrote /analysis into {}", file.display()),
        // A run still writing this file: the analysis above is of the samples so far, and the
        // file is not ours to change.
        Err(grainbox::io::writer::StoreError::Busy(e)) => {
            eprintln!("grainbox: /analysis not stored: {e}")
        }
        Err(e) => {
            eprintln!("grainbox: {e}");
            return ExitCode::from(EXIT_RUNTIME);
        }
    }
    ExitCode::SUCCESS
}

fn plot(path: &std::path::Path, out: &std::path::Path, sets: &[String], quiet: bool) -> ExitCode {
    let result = if path.is_dir() {
        if !sets.is_empty() {
            // Fig. 1 plots measured fluctuations only: no theory constant enters it.
            eprintln!("grainbox: --set: Fig. 1 of a directory uses no theory.* constant; give one run file");
            return ExitCode::from(EXIT_INPUT);
        }
        let (points, skipped) = match figures::sweep_points(path) {
            Ok(x) => x,
            Err(e) => {
                eprintln!("grainbox: {e}");
                return ExitCode::from(EXIT_INPUT);
            }
        };
        for s in &skipped {
            eprintln!("grainbox: {s}");
        }
        if points.is_empty() {
            eprintln!(
                "grainbox: {}: no complete grainbox .h5 run files to plot",
                path.display()
            );
            return ExitCode::from(EXIT_INPUT);
        }
        if !quiet {
            println!("{} runs from {}", points.len(), path.display());
        }
        figures::plot_sweep(&points, &format!("grainbox: {}", path.display()), out)
    } else {
        let a = match analyse_file(path, sets) {
            Ok(a) => a,
            Err(code) => return code,
        };
        if a.fields.is_none() {
            eprintln!(
                "grainbox: {}: no fields in the file: Figs. 4-6 are not drawn",
                path.display()
            );
        }
        figures::plot_run(
            &a,
            Some(path),
            &format!("grainbox: {}", path.display()),
            out,
        )
    };
    match result {
        Ok(_) if quiet => ExitCode::SUCCESS,
        Ok(figs) => {
            for f in &figs {
                println!(
                    "wrote {}  ({}: {})",
                    out.join(&f.file).display(),
                    f.paper,
                    f.caption
                );
            }
            println!("wrote {}", out.join("index.html").display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("grainbox: {e}");
            ExitCode::from(EXIT_RUNTIME)
        }
    }
}

/// `--size WxH`.
fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("{s:?}: expected WIDTHxHEIGHT in pixels, e.g. 960x720");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) = (w.parse().map_err(|_| bad())?, h.parse().map_err(|_| bad())?);
    if !(64..=8192).contains(&w) || !(64..=8192).contains(&h) {
        return Err(format!("{s:?}: each side must be 64 to 8192 pixels"));
    }
    Ok((w, h))
}

/// A bar counting `what` (frames), hidden with --quiet.
fn count_bar(quiet: bool, what: &str, total: usize) -> ProgressBar {
    let bar = ProgressBar::new(total as u64);
    if quiet {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{what} [{{bar:40}}] {{pos}}/{{len}} frames elapsed {{elapsed_precise}} eta {{eta_precise}}"
        ))
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar
}

/// The snapshots of `file` and the frames `range` picks, or the one-line refusal.
fn frames_of(
    file: &Path,
    range: Option<grainbox::io::frames::FrameRange>,
) -> Result<(grainbox::io::frames::FrameFile, Vec<usize>), ExitCode> {
    let f = grainbox::io::frames::FrameFile::open(file).map_err(|e| {
        eprintln!("grainbox: {e}");
        ExitCode::from(EXIT_INPUT)
    })?;
    let which = range
        .unwrap_or_else(grainbox::io::frames::FrameRange::all)
        .indices(f.len());
    if which.is_empty() {
        eprintln!(
            "grainbox: --frames: selects none of the {} frames of {}",
            f.len(),
            file.display()
        );
        return Err(ExitCode::from(EXIT_INPUT));
    }
    Ok((f, which))
}

fn export(
    file: &Path,
    format: grainbox::io::export::Format,
    out: &Path,
    range: Option<grainbox::io::frames::FrameRange>,
    quiet: bool,
) -> ExitCode {
    let (f, which) = match frames_of(file, range) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let bar = count_bar(quiet, "export", which.len());
    match grainbox::io::export::export(&f, format, &which, out, |k| bar.set_position(k as u64)) {
        Ok(paths) => {
            bar.finish_and_clear();
            if !quiet {
                println!(
                    "wrote {} frames of {} disks to {} ({} .. {})",
                    paths.len(),
                    f.disks.radius.len(),
                    out.display(),
                    paths
                        .first()
                        .map_or(String::new(), |p| p.display().to_string()),
                    paths
                        .last()
                        .map_or(String::new(), |p| p.display().to_string()),
                );
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            bar.abandon();
            eprintln!("grainbox: {e}");
            ExitCode::from(EXIT_RUNTIME)
        }
    }
}

fn movie(
    file: &Path,
    out: &Path,
    colour: grainbox::study::movie::Colour,
    fps: f64,
    range: Option<grainbox::io::frames::FrameRange>,
    size: (u32, u32),
    quiet: bool,
) -> ExitCode {
    use grainbox::study::movie;
    if let Err(e) = movie::Container::of(out) {
        eprintln!("grainbox: {e}");
        return ExitCode::from(EXIT_INPUT);
    }
    let (f, which) = match frames_of(file, range) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let bar = count_bar(quiet, "render", which.len());
    let plan = movie::Film {
        colour,
        fps,
        frames: which,
        max: size,
    };
    match movie::film(&f, &plan, out, |k, _| bar.set_position(k as u64)) {
        Ok(w) => {
            bar.finish_and_clear();
            if !quiet {
                println!(
                    "wrote {} ({} frames, {}x{} px, {} fps; 1 s of film = {:.3e} s simulated)",
                    out.display(),
                    w.frames,
                    w.size.0,
                    w.size.1,
                    fps,
                    w.simulated_per_second
                );
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            bar.abandon();
            eprintln!("grainbox: {e}");
            ExitCode::from(
                if e.starts_with("--") || e.contains("ffmpeg, which is not") {
                    EXIT_INPUT
                } else {
                    EXIT_RUNTIME
                },
            )
        }
    }
}

fn main() -> ExitCode {
    // `grainbox ... | head` must end quietly like any Unix tool, not panic on a closed pipe.
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // A bug must still end in one line, not a backtrace.
    std::panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_default();
        let loc = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        eprintln!("grainbox: internal error{loc}: {msg} (please report it)");
    }));
    let cli = Cli::parse();
    match cli.command {
        Command::Check {
            mut scene,
            tolerance,
            quiet,
        } => {
            if let Some(t) = tolerance {
                // The flag is the scene key, so the check sees it as the run would.
                scene.sets.push(format!("run.tolerance={t:e}"));
            }
            match load_with_choice(&scene) {
                Ok((s, choice)) => {
                    check(&s, choice, quiet);
                    ExitCode::SUCCESS
                }
                Err(code) => code,
            }
        }
        Command::Run {
            scene,
            out,
            quiet,
            profile,
            resume,
            update_reference,
        } => match load(&scene) {
            Ok(s) => {
                let s = if update_reference {
                    s.with_output_path(scene.config.with_extension("h5"))
                } else if let Some(o) = out {
                    s.with_output_path(o)
                } else {
                    s
                };
                on_pool(move || run(s, quiet, profile, resume))
            }
            Err(code) => code,
        },
        Command::Analyze { file, sets, quiet } => analyze(&file, &sets, quiet),
        Command::Plot {
            path,
            out,
            sets,
            quiet,
        } => plot(&path, &out, &sets, quiet),
        Command::Export {
            file,
            format,
            out,
            frames,
            quiet,
        } => export(&file, format, &out, frames, quiet),
        Command::Movie {
            file,
            out,
            colour,
            fps,
            frames,
            size,
            quiet,
        } => movie(&file, &out, colour, fps, frames, size, quiet),
        Command::Sweep(args) => sweep(args),
        Command::Reproduce {
            paper,
            out,
            jobs,
            quiet,
        } => reproduce(&paper, &out, jobs, quiet),
        Command::Compare {
            a,
            b,
            tolerance,
            sigmas,
            statistical,
            all,
            quiet,
        } => {
            if !(tolerance >= 0.0 && sigmas > 0.0) {
                eprintln!("grainbox: --sample-tolerance must be >= 0 and --sigmas > 0");
                return ExitCode::from(EXIT_INPUT);
            }
            let opts = compare::Options {
                tolerance,
                sigmas,
                statistical_only: statistical,
            };
            match compare::compare(&a, &b, &opts) {
                Err(e) => {
                    eprintln!("grainbox: {e}");
                    ExitCode::from(EXIT_INPUT)
                }
                Ok(r) if quiet => ExitCode::from(if r.agree() { 0 } else { 1 }),
                Ok(r) => {
                    for d in &r.config_differences {
                        println!("config differs: {d}");
                    }
                    if let Some(keys) = &r.packings {
                        println!(
                            "note: A and B are different packings ({keys}): their statistics differ by the spread between packings, which one run's errors do not hold"
                        );
                    }
                    println!("modes: {}", compare::MODES);
                    let n = r.samples.len() + r.statistics.len();
                    if r.agree() {
                        if all {
                            print!("{}", r.table(true));
                        }
                        println!(
                            "agree: {} arrays within {tolerance:e} of their RMS, {} statistics within {sigmas} σ ({} batches)",
                            r.samples.len(),
                            r.statistics.len(),
                            r.batches
                        );
                        ExitCode::SUCCESS
                    } else {
                        print!("{}", r.table(all));
                        let bad = r
                            .samples
                            .iter()
                            .chain(&r.statistics)
                            .filter(|x| !x.agree)
                            .count();
                        println!("differ: {bad} of {n} compared quantities");
                        ExitCode::from(1)
                    }
                }
            }
        }
    }
}

/// `grainbox reproduce`: both sweeps, analysis, figures, report.
fn reproduce(path: &Path, out: &Path, jobs: Option<usize>, quiet: bool) -> ExitCode {
    let paper = match grainbox::study::reproduce::Paper::load(path, out) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("grainbox: {e}");
            return ExitCode::from(EXIT_INPUT);
        }
    };
    let jobs = match jobs {
        Some(0) => {
            eprintln!("grainbox: --jobs 0: need at least one worker");
            return ExitCode::from(EXIT_INPUT);
        }
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let bar = SweepBar::new(quiet, format!("reproduce {}", path.display()));
    let report = match grainbox::study::reproduce::run(&paper, jobs, &|ev| bar.event(ev)) {
        Ok(r) => r,
        Err(e) => {
            bar.bar.abandon();
            eprintln!("grainbox: {e}");
            return ExitCode::from(EXIT_RUNTIME);
        }
    };
    bar.bar.finish_and_clear();
    print!(
        "{}",
        grainbox::study::reproduce::checks_table(&report.checks)
    );
    for f in &report.failed {
        println!("failed: {f}");
    }
    println!(
        "ran {} runs, skipped {} complete, {} failed; wall {:.1} s; wrote {}",
        report.ran,
        report.skipped,
        report.failed.len(),
        report.seconds,
        report.index.display()
    );
    if report.failed.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_RUNTIME)
    }
}

/// The progress of one or more sweeps: one bar (points done, ETA weighted by particle-steps)
/// and a line per finished point; none per run.
struct SweepBar {
    bar: ProgressBar,
    label: String,
    /// (points to run, done, failed).
    counts: std::sync::Mutex<(usize, usize, usize)>,
}

impl SweepBar {
    fn new(quiet: bool, label: String) -> SweepBar {
        let bar = ProgressBar::new(1);
        if quiet {
            bar.set_draw_target(ProgressDrawTarget::hidden());
        }
        bar.set_style(
            ProgressStyle::with_template(
                "{msg} [{bar:40}] elapsed {elapsed_precise} eta {eta_precise}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        SweepBar {
            bar,
            label,
            counts: std::sync::Mutex::new((0, 0, 0)),
        }
    }

    fn event(&self, ev: sweep::Event) {
        let bar = &self.bar;
        let mut st = self.counts.lock().unwrap_or_else(|e| e.into_inner());
        match ev {
            sweep::Event::Start {
                to_run,
                skipped,
                cost,
            } => {
                // suspend + println: the lines reach stdout even when the bar is hidden (no TTY,
                // Slurm logs), and never interleave with the bar.
                bar.suspend(|| {
                    println!(
                        "{}: {to_run} to run, skipped {skipped} completed",
                        self.label
                    )
                });
                // Position = particle-steps done, so the ETA weighs long and short points fairly.
                bar.set_length(cost.max(1.0) as u64);
                bar.set_position(0);
                bar.reset_eta();
                *st = (to_run, 0, 0);
                bar.set_message(format!("points 0/{to_run}"));
            }
            sweep::Event::Done { point, result } => {
                bar.inc(point.cost() as u64);
                st.1 += 1;
                match &result.outcome {
                    Ok(sweep::Outcome::Ran) => bar.suspend(|| {
                        println!(
                            "ran {} {} ({:.1} s)",
                            point.index, point.name, result.seconds
                        )
                    }),
                    Ok(sweep::Outcome::Elsewhere(why)) => bar.suspend(|| {
                        println!(
                            "left {} {} to another process: {why}",
                            point.index, point.name
                        )
                    }),
                    Err(e) => {
                        st.2 += 1;
                        bar.suspend(|| println!("failed {} {}: {e}", point.index, point.name));
                    }
                }
                let failed = if st.2 > 0 {
                    format!(", {} failed", st.2)
                } else {
                    String::new()
                };
                bar.set_message(format!("points {}/{}{failed}", st.1, st.0));
            }
        }
    }
}

/// `grainbox sweep`: list, emit a Slurm script, summarise, or run.
fn sweep(args: SweepArgs) -> ExitCode {
    let plan = match sweep::Plan::load_with(&args.file, args.out.as_deref(), &args.set) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("grainbox: {e}");
            return ExitCode::from(EXIT_INPUT);
        }
    };
    if args.list {
        use std::io::Write;
        // writeln! on a locked stdout: `--list | head` must end quietly, not in a panic.
        let mut out = std::io::stdout().lock();
        for p in plan.shard(args.shard) {
            let status = match grainbox::io::runfile::RunFile::status(p.path()) {
                grainbox::io::runfile::Status::Missing => "missing",
                grainbox::io::runfile::Status::Incomplete(_) => "incomplete",
                grainbox::io::runfile::Status::Complete(_) => "complete",
            };
            if writeln!(
                out,
                "{}\t{}\t{}\t{status}",
                p.index,
                p.name,
                p.path().display()
            )
            .is_err()
            {
                break;
            }
        }
        return ExitCode::SUCCESS;
    }
    if args.emit_slurm {
        let exe = std::env::current_exe().unwrap_or_else(|_| PathBuf::from("grainbox"));
        let cwd = std::env::current_dir().unwrap_or_else(|_| PathBuf::from("."));
        return match sweep::slurm_script(&plan, &exe, &cwd) {
            Ok(s) => {
                print!("{s}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("grainbox: {e}");
                ExitCode::from(EXIT_RUNTIME)
            }
        };
    }
    if args.summary {
        let s = match sweep::summary(&plan) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("grainbox: {e}");
                return ExitCode::from(EXIT_RUNTIME);
            }
        };
        match sweep::write_summary(&plan, &s) {
            Ok(paths) => {
                let done = plan.points.len() - s.missing.len();
                println!("{done} of {} points complete", plan.points.len());
                if !s.missing.is_empty() {
                    let names: Vec<&str> = s
                        .missing
                        .iter()
                        .map(|&i| plan.points[i].name.as_str())
                        .collect();
                    println!("missing: {}", names.join(" "));
                }
                for p in paths {
                    println!("wrote {}", p.display());
                }
                return ExitCode::SUCCESS;
            }
            Err(e) => {
                eprintln!("grainbox: {e}");
                return ExitCode::from(EXIT_RUNTIME);
            }
        }
    }
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        eprintln!("grainbox: --jobs 0: need at least one worker");
        return ExitCode::from(EXIT_INPUT);
    }
    // SIGINT/SIGTERM (a Slurm preemption): the running points checkpoint, no new one starts;
    // the same command later resumes them.
    let stop = lifecycle::stop_on_signals();
    let opts = sweep::Options {
        jobs,
        shard: args.shard,
        force: args.force,
        stop: Some(std::sync::Arc::clone(&stop)),
    };
    let shard = args.shard.map_or(String::new(), |s| {
        format!(" (shard {}/{})", s.index, s.count)
    });
    let bar = SweepBar::new(args.quiet, format!("sweep {}{shard}", plan.path.display()));
    let t0 = Instant::now();
    let progress = |ev: sweep::Event| bar.event(ev);
    let report = match sweep::run(&plan, &opts, &progress) {
        Ok(r) => r,
        Err(e) => {
            bar.bar.abandon();
            eprintln!("grainbox: {e}");
            return ExitCode::from(EXIT_INPUT);
        }
    };
    bar.bar.finish_and_clear();
    let failed = report.failed().count();
    let elsewhere = report.elsewhere().count();
    let left = if elsewhere > 0 {
        format!(", left {elsewhere} to another process")
    } else {
        String::new()
    };
    println!(
        "done: ran {} points ({failed} failed), skipped {} completed{left}, wall {:.1} s",
        report.ran.len() - elsewhere,
        report.skipped.len(),
        t0.elapsed().as_secs_f64()
    );
    if stop.load(std::sync::atomic::Ordering::SeqCst) {
        println!(
            "interrupted: the stopped points kept their checkpoints; the same command resumes them"
        );
        return ExitCode::from(lifecycle::EXIT_INTERRUPTED as u8);
    }
    if failed > 0 {
        ExitCode::from(EXIT_RUNTIME)
    } else {
        ExitCode::SUCCESS
    }
}
