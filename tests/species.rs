//! Mixtures (`[[particles.species]]`): the tables validated key by key, each disk's mass from
//! its own species, the plate carrying the mixture's weight, the per-species heights against
//! the final state, the run file's `/series/y_species/<name>`, and a resume bit for bit.

use std::cell::RefCell;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use grainbox::run::checkpoint;
use grainbox::run::protocol::{self, Control, Memory, Phase, Progress, RunError, RunState, Silent};
use grainbox::scene::config::{Origin, Scene};

mod common;
use common::bin;

const G: f64 = 981.0;
const PI: f64 = std::f64::consts::PI;

/// Two kinds of monodisperse disks, so that the bed's mass is known exactly: 60 light small
/// ones (a = 0.1 cm, ρ = 0.1 g/cm²) and 20 heavy larger ones (a = 0.15 cm, ρ = 0.4 g/cm²).
const MIXTURE: &str = r#"
[[particles.species]]
name = "light"
count = 60
density = 0.1
radius = 0.1

[[particles.species]]
name = "heavy"
count = 20
density = 0.4
radius = 0.15

[contact]
k_n = 1.0e5
k_s = 1.0e5
gamma_n = 200.0
mu = 0.2

[box]
width = 1.0
height = 1.0e4

[drive]
amplitude = 0.01
frequency = 100.0

[run]
dt = 5.0e-6
relax_steps = 40000
warmup_cycles = 2
measure_cycles = 10

[output]
path = "out/mixture.h5"
"#;

/// The exact mass of [`MIXTURE`]'s bed, g.
fn mixture_mass() -> f64 {
    PI * (60.0 * 0.1 * 0.1 * 0.1 + 20.0 * 0.4 * 0.15 * 0.15)
}

fn scene(sets: &[&str]) -> Result<Scene, String> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scene::from_toml(MIXTURE, Origin::File("mixture.toml".into()), &sets).map_err(|e| e.to_string())
}

/// The refusal of `text` (a mixture table in place of [`MIXTURE`]'s species), as one line.
fn refusal(species: &str, extra: &[&str]) -> String {
    let text = MIXTURE
        .split("[contact]")
        .nth(1)
        .map(|rest| format!("{species}\n[contact]{rest}"))
        .unwrap();
    let sets: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    let e = Scene::from_toml(&text, Origin::File("m.toml".into()), &sets)
        .expect_err("must be refused")
        .to_string();
    assert_eq!(e.lines().count(), 1, "{e}");
    e
}

/// The species as read, and the whole bed's values derived from them by hand: N = 80, the
/// count-weighted mean radius 0.1125 cm, and the density of the bed's area Σ n ρ a² / Σ n a².
#[test]
fn species_are_read_with_the_bed_they_make() {
    let s = scene(&[]).unwrap();
    let p = &s.particles;
    assert_eq!(p.species.len(), 2);
    assert_eq!(
        (p.species[0].name.as_str(), p.species[1].name.as_str()),
        ("light", "heavy")
    );
    assert_eq!(p.count, 80);
    assert!((p.radius.mean - (60.0 * 0.1 + 20.0 * 0.15) / 80.0).abs() < 1e-15);
    let area2 = 60.0 * 0.01 + 20.0 * 0.0225;
    let rho = (60.0 * 0.1 * 0.01 + 20.0 * 0.4 * 0.0225) / area2;
    assert!((p.density - rho).abs() < 1e-15, "{} vs {rho}", p.density);
    // N ρ π <a²> is the bed's mass, as `check` reports it.
    let d = protocol::derive(&s);
    assert!((d.seeded_mass / mixture_mass() - 1.0).abs() < 1e-14);
    assert!((d.total_mass / mixture_mass() - 1.0).abs() < 1e-12);
    // Disks are numbered species by species.
    assert_eq!(p.species_of(0), 0);
    assert_eq!(p.species_of(59), 0);
    assert_eq!(p.species_of(60), 1);
    assert_eq!(p.species_of(79), 1);
    // The step limit is the lightest disk's: the light species' (m = 3.1e-3 g < 2.8e-2 g).
    let light = grainbox::scene::preflight::DtLimit::of(
        0.1,
        &p.species[0].radius,
        &s.law,
        &s.wall_law,
        s.run.integrator,
        s.impact_speed(),
    );
    assert_eq!(s.dt_limit().dt_max, light.dt_max);
    // With run.dt = "auto" the placeholder step is half the lightest disk's limit.
    let auto = scene(&["run.dt=\"auto\""]).unwrap();
    let margin = grainbox::scene::config::AUTO_STABILITY_MARGIN;
    assert_eq!(auto.run.dt, margin * light.dt_max);
    // Unnamed species are numbered from 1.
    let text = MIXTURE.replace("name = \"light\"\n", "");
    let s = Scene::from_toml(&text, Origin::Default, &[]).unwrap();
    assert_eq!(s.particles.species[0].name, "species1");
}

#[test]
fn bad_species_are_refused_by_their_key() {
    let one = "[[particles.species]]\ncount = 10\ndensity = 0.1\nradius = 0.1\n";
    let cases: [(String, &[&str], &str, &str); 11] = [
        (
            one.into(),
            &["particles.count=5"],
            "particles.count",
            "not used with",
        ),
        (
            one.into(),
            &["particles.density=0.2"],
            "particles.density",
            "not used with",
        ),
        (
            one.replace("density = 0.1\n", ""),
            &[],
            "particles.species[1].density",
            "missing",
        ),
        (
            format!("{one}{}", one.replace("count = 10", "count = 0")),
            &[],
            "particles.species[2].count",
            "[1,",
        ),
        (
            one.replace("radius = 0.1", "radius = -0.1"),
            &[],
            "particles.species[1].radius",
            "> 0",
        ),
        (
            format!("{one}colour = \"red\"\n"),
            &[],
            "particles.species[1].colour",
            "unknown key",
        ),
        (
            format!("{one}name = \"a/b\"\n"),
            &[],
            "particles.species[1].name",
            "'/'",
        ),
        (
            format!("{one}name = \"x\"\n{one}name = \"x\"\n"),
            &[],
            "particles.species[2].name",
            "another species",
        ),
        // More disks than the machine holds: the species are named, not particles.count.
        (
            one.replace("count = 10", "count = 1000000000"),
            &[],
            "particles.species",
            "GiB",
        ),
        // A name that a later unnamed species takes by default.
        (
            format!("{one}name = \"species2\"\n{one}"),
            &[],
            "particles.species[2].name",
            "another species",
        ),
        (
            one.into(),
            &["particles.initial=\"configs/brazil_nut.csv\""],
            "particles.species",
            "particles.initial",
        ),
    ];
    for (species, sets, key, why) in cases {
        let e = refusal(&species, sets);
        assert!(e.contains(&format!("{key} = ")), "want {key}: {e}");
        assert!(e.contains(why), "want '{why}': {e}");
    }
    // A wrongly typed key of a --set array is the --set's, not the file's.
    let e = refusal(
        one,
        &["particles.species=[{count=1.5, density=0.1, radius=0.1}]"],
    );
    assert!(e.starts_with("--set: particles.species[1].count"), "{e}");
    // A radius distribution is checked like [particles.radius]'s.
    let dist = "[[particles.species]]\ncount = 10\ndensity = 0.1\nradius = { mean = 0.1, std = 0.01, min = 0.2, max = 0.1 }\n";
    let e = refusal(dist, &[]);
    assert!(e.contains("particles.species[1].radius.min = 0.2"), "{e}");
}

/// Truth (docs/physics.md §16.3, as for one kind of disk): the time-mean force of the plate on
/// a bed that never reaches the lid is its weight M g, here M of two densities. Each disk's mass
/// is checked against its own species (told apart by radius, not by the numbering).
#[test]
fn the_plate_carries_the_mixtures_weight_and_each_disk_its_density() {
    let s = scene(&[]).unwrap();
    let sim = protocol::build(&s).unwrap();
    let p = sim.particles();
    for i in 0..p.len() {
        let (rho, a) = if p.radius[i] == 0.1 {
            (0.1, 0.1)
        } else {
            (0.4, 0.15)
        };
        assert_eq!(p.radius[i], a);
        assert!((p.mass[i] / (rho * PI * a * a) - 1.0).abs() < 1e-15);
        assert_eq!(
            s.particles.species_of(p.id[i]),
            usize::from(a == 0.15),
            "disk {} (a = {a})",
            p.id[i]
        );
    }
    // A bed poured under a low lid (docs/physics.md §21) keeps each disk's density.
    let low = scene(&["box.height=8"]).unwrap();
    assert!(protocol::poured(&low));
    let poured = protocol::build(&low).unwrap();
    let q = poured.particles();
    for i in 0..q.len() {
        let rho = if q.radius[i] == 0.1 { 0.1 } else { 0.4 };
        let a = q.radius[i];
        assert!(
            (q.mass[i] / (rho * PI * a * a) - 1.0).abs() < 1e-15,
            "poured disk {i}"
        );
    }
    let out = protocol::run(&s, sim, &mut Memory::default(), &mut Silent).unwrap();
    // Newton's second law for the whole bed from the first sample to the last: the plate's
    // impulse W Σ p_o Δt is M g T plus the change of the bed's momentum M ΔV_y.
    let (m, w) = (mixture_mass(), s.geometry.width);
    let x = &out.samples;
    let impulse: f64 = x
        .windows(2)
        .map(|p| p[1].p_o * (p[1].t - p[0].t))
        .sum::<f64>()
        * w;
    let span = x[x.len() - 1].t - x[0].t;
    let balance = m * G * span + m * (x[x.len() - 1].v_y - x[0].v_y);
    let mean = impulse / (span * w);
    eprintln!(
        "mixture: mean p_o = {mean:.4} dyn/cm, M g/W = {:.4} dyn/cm; impulse / (M g T + M dV) = {:.6}",
        m * G / w,
        impulse / balance
    );
    assert!(
        (impulse / balance - 1.0).abs() < 1e-3,
        "impulse / balance = {}",
        impulse / balance
    );
    // And the weight alone to a few per cent: the bed's momentum swings by about M v_w.
    assert!((mean / (m * G / w) - 1.0).abs() < 0.05);
}

/// Each species' height at the last sample, recomputed from the final state with the species
/// told apart by radius; the mass-weighted mean of the species' heights is the bed's centre of
/// mass, y_exp + y_rest, above the plate.
#[test]
fn species_heights_match_the_state_and_the_centre_of_mass() {
    let s = scene(&["run.measure_cycles=2"]).unwrap();
    let mut sink = Memory::default();
    let out = protocol::run(&s, protocol::build(&s).unwrap(), &mut sink, &mut Silent).unwrap();
    let k = 2;
    assert_eq!(out.heights.len(), k * out.samples.len());
    assert_eq!(sink.heights, out.heights);
    let p = out.sim.particles();
    let plate = out.samples.last().unwrap().wall_y;
    let mut sums = [(0.0, 0.0); 2];
    for i in 0..p.len() {
        let s = &mut sums[usize::from(p.radius[i] == 0.15)];
        s.0 += p.mass[i];
        s.1 += p.mass[i] * p.y.value(i);
    }
    let last = &out.heights[out.heights.len() - k..];
    for (c, (m, my)) in sums.iter().enumerate() {
        let want = my / m - plate;
        assert!(
            (last[c] - want).abs() < 1e-12,
            "species {c}: {} vs {want}",
            last[c]
        );
    }
    let y_rest = out.summary.y_rest;
    let m = mixture_mass();
    let (m_light, m_heavy) = (PI * 60.0 * 0.001, PI * 20.0 * 0.4 * 0.0225);
    for (row, x) in out.samples.iter().enumerate() {
        let h = &out.heights[row * k..row * k + k];
        let com = (m_light * h[0] + m_heavy * h[1]) / m + x.wall_y;
        assert!(
            (com - (x.y_exp + y_rest)).abs() < 1e-9,
            "sample {row}: {com} vs {}",
            x.y_exp + y_rest
        );
    }
}

/// Sets `flag` once the measured phase reports `at` cycles.
struct StopAt<'a> {
    at: u64,
    measuring: bool,
    flag: &'a AtomicBool,
}

impl Progress for StopAt<'_> {
    fn phase(&mut self, phase: Phase, _: u64) {
        self.measuring = phase == Phase::Measure;
    }
    fn advance(&mut self, done: u64) {
        if self.measuring && done >= self.at {
            self.flag.store(true, Ordering::Relaxed);
        }
    }
}

/// Stopped mid-measurement, checkpointed and resumed: the samples and the species' heights are
/// bit-identical to an uninterrupted run's.
#[test]
fn a_mixture_resumes_bit_for_bit() {
    let s = scene(&["run.relax_steps=3000", "run.measure_cycles=4"]).unwrap();
    let whole = protocol::run(
        &s,
        protocol::build(&s).unwrap(),
        &mut Memory::default(),
        &mut Silent,
    )
    .unwrap();
    let flag = AtomicBool::new(false);
    let last = RefCell::new(Vec::new());
    let mut save = |st: &RunState| {
        *last.borrow_mut() = checkpoint::encode(&s, st, 0.0);
        Ok(())
    };
    let mut ctl = Control {
        stop: Some(&flag),
        checkpoint: Some(&mut save),
        every_steps: None,
        every_seconds: f64::INFINITY,
    };
    let mut progress = StopAt {
        at: 2,
        measuring: false,
        flag: &flag,
    };
    let st = RunState::fresh(protocol::build(&s).unwrap());
    match protocol::run_from(&s, st, &mut Memory::default(), &mut progress, &mut ctl) {
        Err(RunError::Interrupted { checkpointed, .. }) => assert!(checkpointed),
        other => panic!("expected an interruption, got {:?}", other.map(|_| ())),
    }
    let bytes = last.into_inner();
    let (st, _) = checkpoint::decode(&s, &bytes, Path::new("m.ckpt")).unwrap();
    assert!(!st.heights.is_empty(), "stopped after some samples");
    let mut sink = Memory::default();
    let done = protocol::run_from(&s, st, &mut sink, &mut Silent, &mut Control::none()).unwrap();
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
    assert_eq!(bits(&done.heights), bits(&whole.heights));
    assert_eq!(bits(&sink.heights), bits(&whole.heights));
    let y = |o: &protocol::Outcome| {
        o.samples
            .iter()
            .map(|x| x.y_exp.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(y(&done), y(&whole));
    // A checkpoint of the mixture is not one of the same bed without its species.
    let one =
        Scene::from_toml(include_str!("../configs/quick.toml"), Origin::Default, &[]).unwrap();
    assert!(checkpoint::decode(&one, &bytes, Path::new("m.ckpt")).is_err());
}

/// From the command line: `check` lists the species, `run` writes `/series/y_species/<name>`
/// (cm, as long as `/series/t`), and `analyze` reports each species' height.
#[test]
fn run_file_holds_the_species_heights() {
    let dir = std::env::temp_dir().join(format!("grainbox_species_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("mixture.toml");
    std::fs::write(&cfg, MIXTURE).unwrap();
    let out = dir.join("mixture.h5");
    let o = bin().args(["check"]).arg(&cfg).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        text.contains("species light") && text.contains("60 disks, rho = 0.1 g/cm^2, a = 0.1 cm"),
        "{text}"
    );
    let o = bin()
        .arg("run")
        .arg(&cfg)
        .args(["--quiet", "--set", "run.measure_cycles=4"])
        .args(["--set", "output.snapshot_every=2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let f = hdf5::File::open(&out).unwrap();
    let t: Vec<f64> = f.dataset("series/t").unwrap().read_raw().unwrap();
    assert_eq!(t.len(), 400);
    for name in ["light", "heavy"] {
        let ds = f.dataset(&format!("series/y_species/{name}")).unwrap();
        let y: Vec<f64> = ds.read_raw().unwrap();
        assert_eq!(y.len(), t.len());
        let units: hdf5::types::VarLenUnicode = ds.attr("units").unwrap().read_scalar().unwrap();
        assert_eq!(units.as_str(), "cm");
        // A bed 2–4 cm deep: every centre of mass between a radius and the bed's top.
        assert!(
            y.iter().all(|h| *h > 0.1 && *h < 5.0),
            "{name}: {:?}",
            &y[..3]
        );
    }
    // The snapshots' H5MD species: each disk's, against its radius (a = 0.15 cm: heavy).
    let kind: Vec<i32> = f
        .dataset("particles/disks/species")
        .unwrap()
        .read_raw()
        .unwrap();
    let radius: Vec<f64> = f
        .dataset("particles/disks/radius")
        .unwrap()
        .read_raw()
        .unwrap();
    assert_eq!(kind.len(), 80);
    for (k, a) in kind.iter().zip(&radius) {
        assert_eq!(*k, i32::from(*a == 0.15), "{k} {a}");
    }
    drop(f);
    let run = grainbox::io::runfile::RunFile::open(&out).unwrap();
    assert_eq!(run.series.y_species.len(), 2);
    assert_eq!(run.series.y_species[1].0, "heavy");
    let o = bin().arg("analyze").arg(&out).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("height of species heavy, dh"), "{text}");
    let figs = dir.join("figs");
    let o = bin()
        .arg("plot")
        .arg(&out)
        .arg("--out-dir")
        .arg(&figs)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(figs.join("species.png").is_file());
    // compare: the species' heights sample by sample; a file whose heavy species moved 1 mm
    // differs.
    let o = bin().arg("compare").arg(&out).arg(&out).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // The seven series, the two species' and the three fields.
    assert!(text.contains("agree: 12 arrays"), "{text}");
    let moved = dir.join("moved.h5");
    std::fs::copy(&out, &moved).unwrap();
    {
        let f = hdf5::File::open_rw(&moved).unwrap();
        let ds = f.dataset("series/y_species/heavy").unwrap();
        let y: Vec<f64> = ds.read_raw().unwrap();
        let y: Vec<f64> = y.iter().map(|h| h + 0.1).collect();
        ds.write(&y[..]).unwrap();
    }
    let o = bin().arg("compare").arg(&out).arg(&moved).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert!(text.contains("y_species/heavy"), "{text}");
    // ... and statistically: the heavy species' mean height is 0.1 cm off, many σ.
    let o = bin()
        .args(["compare", "--statistical"])
        .arg(&out)
        .arg(&moved)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{text}");
    assert!(text.contains("mean y_species/heavy"), "{text}");
    // A run whose heavy species is a little heavier is the same packing, statistically
    // compared (a density draws no disk); one with another count is not.
    let config_of = |density: &str, count: &str| {
        let text = MIXTURE
            .replace("density = 0.4", &format!("density = {density}"))
            .replace("count = 20", &format!("count = {count}"));
        let p = dir.join(format!("m_{density}_{count}.toml"));
        std::fs::write(&p, text).unwrap();
        let h5 = dir.join(format!("m_{density}_{count}.h5"));
        let o = bin()
            .arg("run")
            .arg(&p)
            .args(["--quiet", "--set", "run.measure_cycles=4", "--out"])
            .arg(&h5)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        h5
    };
    let (base, denser, more) = (
        config_of("0.4", "20"),
        config_of("0.41", "20"),
        config_of("0.4", "21"),
    );
    let packings = |b: &Path| {
        let o = bin().arg("compare").arg(&base).arg(b).output().unwrap();
        String::from_utf8_lossy(&o.stdout).contains("different packings")
    };
    assert!(!packings(&denser));
    assert!(packings(&more));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The per-cycle means of a species' height: a series that steps by 1 cm each cycle, with a
/// zero-mean wiggle inside the cycle, gives each cycle's level.
#[test]
fn species_heights_are_averaged_per_cycle() {
    let y: Vec<f64> = (0..40)
        .map(|k| (k / 10) as f64 + if k % 2 == 0 { 0.1 } else { -0.1 })
        .collect();
    let h = grainbox::study::analysis::run::SpeciesHeight::of("a", &y, 10);
    assert_eq!(h.per_cycle.len(), 4);
    for (c, m) in h.per_cycle.iter().enumerate() {
        assert!((m - c as f64).abs() < 1e-12, "{c}: {m}");
    }
    assert!((h.mean - 1.5).abs() < 1e-12);
}
