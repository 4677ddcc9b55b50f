//! Checkpoints: a run's complete state between two steps ([`RunState`]), in a small binary
//! format, written atomically, so that `grainbox run --resume` continues bit for bit.
//!
//! What is stored is listed field by field in [`encode`]: every Gear derivative of x, y and θ,
//! radii and masses, forces of the last step (velocity Verlet reuses them), the Verlet table with
//! its δs column, the plate candidate lists and their δs, the displacement reference, the build
//! counter (it schedules the spatial renumbering), clock, step counter, plate phase origin,
//! impulse counter, energy ledger, and the observer's accumulators. What is not stored is either
//! set from the scene (law, geometry, dt, integrator, limits) or a cache rebuilt on demand (the
//! parallel loop's split of the table, scratch buffers). Numbers are stored as their IEEE-754 bits, so a
//! read gives back the same bits, and write → read → write gives the same bytes.
//!
//! Layout: magic, format version, program version and git revision, a fingerprint of the scene,
//! the payload, and an FNV-1a checksum of everything before it (a truncated or damaged file is
//! refused, not half-read).

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::engine::access::{Saved, SavedTable};
use crate::engine::step::Ledger;
use crate::model::integrate::Gear;
use crate::run::observe::{Bins, Fields, Flow, Observer, Sample};
use crate::run::protocol::{self, RunState};
use crate::scene::config::Scene;

/// First bytes of every checkpoint file.
const MAGIC: &[u8; 16] = b"grainbox-ckpt\0\0\0";
/// Version of the layout below; bump on any change. 2: the scene fingerprint hashes the
/// trajectory's keys by name and bits ([`scene_fingerprint`]; 1 hashed the whole scene's debug
/// text, output path and checkpoint cadence included).
/// 3: the particles' numbers as created (`Particles::id`) after N.
/// 4: the snapshot frames taken so far after the samples.
/// 5: the species' heights at every sample after the samples (none without species).
const FORMAT: u32 = 5;

/// The checkpoint file belonging to an output file: `<output>.ckpt`.
pub fn path_for(output: &Path) -> PathBuf {
    let mut s = output.as_os_str().to_owned();
    s.push(".ckpt");
    PathBuf::from(s)
}

/// FNV-1a, 64 bit: a checksum with no dependency, good enough against truncation and bit rot
/// (not against an adversary).
fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Fingerprint of exactly the scene values that determine a run's trajectory and what it stores
/// (the samples of `/series`, the grid of `/fields`), and of nothing else: a checkpoint is
/// continued only by a scene with the same fingerprint.
///
/// Hashed, by name and IEEE-754 bits of the validated value (so `1` and `1.0`, a comment, the
/// key order, a default written out, or a value moved between the file and `--set` do not
/// matter): every `particles.*` (`count`, `density`, `radius.mean`, `radius.std`, `radius.min`,
/// `radius.max`), every `contact.*` (`law`, `k_n`, `k_s`, `gamma_n`, `mu`, `shear_truncation`,
/// `onset_correction`), every `box.*` (`width`, `height`, `gravity`), every `drive.*`
/// (`amplitude`, `frequency`), `run.dt`, `run.seed`, `run.relax_steps`, `run.warmup_cycles`,
/// `run.measure_cycles`, `run.samples_per_cycle`, `run.skin`, `run.integrator`,
/// `run.max_overlap`, `output.y_bins`, `output.phase_bins`, `output.y_max`.
///
/// Left out, and so free to change between a stop and `--resume`:
/// * `output.path` (and `--out`): where to write, not what. The same file spelled another way
///   (`./dir/a.h5`, `dir/a.h5`, an absolute path), another working directory, a moved run
///   directory. The checkpoint is looked for at `<output>.ckpt` of the path given.
/// * `run.checkpoint_every`, `run.checkpoint_minutes`: how often to checkpoint. The cadence
///   only moves batch boundaries ([`crate::run::protocol`]'s `Gate::batch` ends a batch at every
///   checkpoint), and [`crate::engine::step::Simulation::advance`] gives the same bits for any
///   split into batches (`tests/reliability.rs::fused_batches_equal_plain_steps`); a
///   checkpoint only reads the state.
/// * every `theory.*` (`t`, `q`, `r`, `gamma`, `e_w`, `a`): read by the analysis only, never by
///   the simulation.
///
/// The resumed file's `config` records the values of the command that finished it. (Outside the
/// scene, the thread count and `--profile` do not change the bits either.)
///
/// Tested end to end in `tests/resume_keys.rs`. The structs are destructured without `..`, so
/// a field added to [`Scene`] does not compile until it is hashed here or left out on purpose.
pub fn scene_fingerprint(scene: &Scene) -> u64 {
    use crate::model::integrate::Integrator;
    use crate::scene::config::{
        BoxGeom, Drive, OutputParams, Particles, RadiusDist, RunParams, TheoryParams,
    };
    let Scene {
        particles,
        contact,
        law,
        wall,
        wall_law: _, // the wall's constants are hashed below; its law is `law`
        geometry,
        drive,
        run,
        output,
        theory,
        effective_toml: _, // the text: comments and spelling do not change the run
    } = scene;
    let Particles {
        count,
        density,
        radius,
        species,
        initial,
    } = particles;
    let RadiusDist {
        mean,
        std,
        min,
        max,
    } = radius;
    let crate::model::contact::CundallStrack {
        k_n,
        k_s,
        gamma_n,
        mu,
        shear_truncation,
        onset_correction,
    } = contact;
    let BoxGeom {
        width,
        height,
        gravity,
        sidewalls,
    } = geometry;
    let Drive {
        amplitude,
        frequency,
        waveform,
    } = drive;
    let RunParams {
        dt,
        dt_rule: _, // the step itself is hashed; "auto" resolves to the same step every time
        tolerance: _, // what the step was chosen for: the step is hashed
        seed,
        relax_steps,
        warmup_cycles,
        measure_cycles,
        samples_per_cycle,
        skin,
        integrator,
        max_overlap,
        checkpoint_every: _,   // cadence: batch boundaries only, the same bits
        checkpoint_minutes: _, // cadence by wall time: the same
    } = run;
    let OutputParams {
        path: _, // where to write, not what
        y_bins,
        phase_bins,
        x_bins,
        y_max,
        final_state: _, // written after the run: not part of it
        snapshots,
    } = output;
    let crate::scene::config::Snapshots {
        every: snap_every,
        from: snap_from,
        cycles: snap_cycles,
    } = snapshots;
    // The analysis' constants: the simulation never reads them.
    let TheoryParams {
        t: _,
        q: _,
        r: _,
        gamma: _,
        e_w: _,
        a: _,
    } = theory;

    let mut e = Enc::default();
    let mut f = |name: &str, v: f64| {
        e.bytes(name.as_bytes());
        e.f64(v);
    };
    f("particles.density", *density);
    f("particles.radius.mean", *mean);
    f("particles.radius.std", *std);
    f("particles.radius.min", *min);
    f("particles.radius.max", *max);
    f("contact.k_n", *k_n);
    f("contact.k_s", *k_s);
    f("contact.gamma_n", *gamma_n);
    f("contact.mu", *mu);
    f("box.width", *width);
    f("box.height", *height);
    f("box.gravity", *gravity);
    f("drive.amplitude", *amplitude);
    f("drive.frequency", *frequency);
    f("run.dt", *dt);
    f("run.skin", *skin);
    f("run.max_overlap", *max_overlap);
    // What the file stores: the frames taken so far are in the checkpoint.
    f("output.snapshot_every", *snap_every);
    f("output.snapshot_from", *snap_from);
    f("output.snapshot_cycles", *snap_cycles);
    let mut u = |name: &str, v: u64| {
        e.bytes(name.as_bytes());
        e.u64(v);
    };
    u("particles.count", *count as u64);
    u("contact.shear_truncation", *shear_truncation as u64);
    u("contact.onset_correction", *onset_correction as u64);
    u("run.seed", *seed);
    u("run.relax_steps", *relax_steps);
    u("run.warmup_cycles", *warmup_cycles);
    u("run.measure_cycles", *measure_cycles);
    u("run.samples_per_cycle", *samples_per_cycle);
    u("output.y_bins", *y_bins as u64);
    u("output.phase_bins", *phase_bins as u64);
    e.bytes(b"run.integrator");
    e.bytes(match integrator {
        Integrator::Gear5 => b"gear5",
        Integrator::VelocityVerlet => b"verlet",
    });
    e.bytes(b"output.y_max");
    e.opt_f64(*y_max);
    // The default law adds nothing, so that checkpoints written before `contact.law` existed
    // still resume.
    if !matches!(law, crate::model::laws::Law::CundallStrack(_)) {
        e.bytes(b"contact.law");
        e.bytes(law.name().as_bytes());
    }
    // Plates of their own constants add them, so that checkpoints written before
    // `[contact.wall]` existed still resume.
    if wall != contact {
        e.bytes(b"contact.wall");
        for v in [wall.k_n, wall.k_s, wall.gamma_n, wall.mu] {
            e.f64(v);
        }
    }
    // A flow grid adds itself (it is checkpointed), so that checkpoints without one resume.
    if *x_bins > 0 {
        e.bytes(b"output.x_bins");
        e.u64(*x_bins as u64);
    }
    // Sidewalls add themselves, so that checkpoints of the periodic box still resume.
    if sidewalls.on() {
        e.bytes(b"box.sidewalls");
        e.bool(*sidewalls == crate::model::wall::Sidewalls::Moving);
    }
    // Any drive but the paper's adds its waveform, so that checkpoints written before
    // `drive.waveform` existed still resume.
    if !drive.is_papers() {
        use crate::model::drive::Waveform;
        e.bytes(b"drive.waveform");
        match *waveform {
            Waveform::Sine { amplitude, phase } => {
                e.bytes(b"sine");
                e.f64(amplitude);
                e.f64(phase);
            }
            Waveform::Harmonics { phase, .. } => {
                e.bytes(b"harmonics");
                e.f64(phase);
                for h in waveform.terms() {
                    e.u64(h.n as u64);
                    e.f64(h.amplitude);
                    e.f64(h.phase);
                }
            }
            Waveform::Taps { amplitude, every } => {
                e.bytes(b"taps");
                e.f64(amplitude);
                e.u64(every);
            }
        }
    }
    // A mixture adds its species (their names name its output), so that one kind hashes as
    // before.
    for s in species {
        e.bytes(b"particles.species");
        e.bytes(s.name.as_bytes());
        e.u64(s.count as u64);
        for v in [
            s.density,
            s.radius.mean,
            s.radius.std,
            s.radius.min,
            s.radius.max,
        ] {
            e.f64(v);
        }
    }
    if let Some(state) = initial {
        e.bytes(b"particles.initial");
        for bits in state.bits() {
            e.u64(bits);
        }
    }
    fnv1a(&e.0)
}

fn program() -> String {
    format!("{} {}", crate::VERSION, crate::GIT_REV.unwrap_or("unknown"))
}

#[derive(Default)]
struct Enc(Vec<u8>);

impl Enc {
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
    fn bool(&mut self, v: bool) {
        self.0.push(v as u8);
    }
    fn bytes(&mut self, v: &[u8]) {
        self.u64(v.len() as u64);
        self.0.extend_from_slice(v);
    }
    fn f64s(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        for &x in v {
            self.f64(x);
        }
    }
    fn u32s(&mut self, v: &[u32]) {
        self.u64(v.len() as u64);
        for &x in v {
            self.0.extend_from_slice(&x.to_le_bytes());
        }
    }
    fn u64s(&mut self, v: &[u64]) {
        self.u64(v.len() as u64);
        for &x in v {
            self.u64(x);
        }
    }
    fn opt_f64(&mut self, v: Option<f64>) {
        self.bool(v.is_some());
        self.f64(v.unwrap_or(0.0));
    }
    fn gear(&mut self, g: &Gear) {
        for r in &g.r {
            self.f64s(r);
        }
    }
    fn bins(&mut self, b: &Bins) {
        self.f64(b.y0);
        self.f64(b.dy);
        self.u64(b.n as u64);
    }
}

struct Dec<'a> {
    buf: &'a [u8],
    pos: usize,
}

/// Why a checkpoint cannot be used; the message says what to do.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// Reading or writing the file failed.
    #[error("{path}: {what}: {source}")]
    Io {
        /// The checkpoint file.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not a usable checkpoint for this scene and program.
    #[error("{path}: {reason}")]
    Refused {
        /// The checkpoint file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

type DecResult<T> = Result<T, String>;

impl<'a> Dec<'a> {
    fn take(&mut self, n: usize) -> DecResult<&'a [u8]> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.buf.len())
            .ok_or_else(|| "ends early (truncated?)".to_string())?;
        let s = &self.buf[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u64(&mut self) -> DecResult<u64> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    fn f64(&mut self) -> DecResult<f64> {
        Ok(f64::from_bits(self.u64()?))
    }
    fn bool(&mut self) -> DecResult<bool> {
        match self.take(1)?[0] {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(format!("bad flag byte {b}")),
        }
    }
    fn len(&mut self, elem: usize) -> DecResult<usize> {
        let n = self.u64()? as usize;
        // A length the rest of the file cannot hold is damage, not a huge allocation.
        if n.saturating_mul(elem) > self.buf.len() - self.pos {
            return Err(format!("array of {n} elements does not fit in the file"));
        }
        Ok(n)
    }
    fn bytes(&mut self) -> DecResult<&'a [u8]> {
        let n = self.len(1)?;
        self.take(n)
    }
    fn f64s(&mut self) -> DecResult<Vec<f64>> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
    fn u32s(&mut self) -> DecResult<Vec<u32>> {
        let n = self.len(4)?;
        (0..n)
            .map(|_| Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4"))))
            .collect()
    }
    fn u64s(&mut self) -> DecResult<Vec<u64>> {
        let n = self.len(8)?;
        (0..n).map(|_| self.u64()).collect()
    }
    fn opt_f64(&mut self) -> DecResult<Option<f64>> {
        let some = self.bool()?;
        let v = self.f64()?;
        Ok(some.then_some(v))
    }
    /// An f64 array that must have one entry per particle.
    fn sized(&mut self, n: usize) -> DecResult<Vec<f64>> {
        let v = self.f64s()?;
        if v.len() != n {
            return Err(format!("a particle array has {} entries, not {n}", v.len()));
        }
        Ok(v)
    }
    fn gear(&mut self, n: usize) -> DecResult<Gear> {
        let mut g = Gear::zeros(n);
        for r in g.r.iter_mut() {
            *r = self.sized(n)?;
        }
        Ok(g)
    }
    fn bins(&mut self) -> DecResult<Bins> {
        Ok(Bins {
            y0: self.f64()?,
            dy: self.f64()?,
            n: self.u64()? as usize,
        })
    }
}

/// The checkpoint bytes of `st`, a run of `scene`; `wall_seconds` is the wall time the run has
/// cost so far (all sessions), s.
pub fn encode(scene: &Scene, st: &RunState, wall_seconds: f64) -> Vec<u8> {
    let mut e = Enc::default();
    e.0.extend_from_slice(MAGIC);
    e.0.extend_from_slice(&FORMAT.to_le_bytes());
    e.bytes(program().as_bytes());
    e.u64(scene_fingerprint(scene));
    e.f64(wall_seconds);

    // Destructured without `..`: a field the engine adds to its saved state must be written.
    let Saved {
        particles: p,
        table: nb,
        pair_me,
        drive_start,
        time,
        steps,
        bottom_force,
        top_force,
        bottom_impulse,
        worst_overlap,
        ledger,
    } = st.sim.saved();
    e.u64(p.len() as u64);
    e.u32s(&p.id);
    for v in [&p.radius, &p.mass, &p.inv_mass, &p.inv_inertia] {
        e.f64s(v);
    }
    for g in [&p.x, &p.y, &p.theta] {
        e.gear(g);
    }
    for v in [&p.fx, &p.fy, &p.torque] {
        e.f64s(v);
    }
    let SavedTable {
        skin,
        start,
        nbr,
        shear,
        x_ref,
        y_ref,
        bottom,
        top,
        bottom_shear,
        top_shear,
        left,
        right,
        left_shear,
        right_shear,
        builds,
    } = nb;
    e.f64(skin);
    e.u32s(&start);
    e.u32s(&nbr);
    e.f64s(&shear);
    e.f64s(&x_ref);
    e.f64s(&y_ref);
    e.u32s(&bottom);
    e.u32s(&top);
    e.f64s(&bottom_shear);
    e.f64s(&top_shear);
    // Only a box with sidewalls has their candidates and springs: checkpoints of the periodic
    // box keep the layout they had before sidewalls existed.
    if scene.geometry.sidewalls.on() {
        e.u32s(&left);
        e.u32s(&right);
        e.f64s(&left_shear);
        e.f64s(&right_shear);
    }
    e.u64(builds);
    e.f64s(&pair_me);
    e.opt_f64(drive_start);
    e.f64(time);
    e.u64(steps);
    e.f64(bottom_force);
    e.f64(top_force);
    e.f64(bottom_impulse);
    e.f64(worst_overlap.0);
    e.u64(worst_overlap.1 as u64);
    e.bool(ledger.is_some());
    let l = ledger.unwrap_or_default();
    for v in [l.plate_work, l.damping, l.friction] {
        e.f64(v);
    }

    e.bool(st.rest.is_some());
    if let Some((y_rest, bins)) = &st.rest {
        e.f64(*y_rest);
        e.bins(bins);
    }
    e.bool(st.observer.is_some());
    if let Some(o) = &st.observer {
        e.f64(o.y_rest);
        e.f64(o.last_time);
        e.f64(o.last_impulse);
        let f = &o.fields;
        e.bins(&f.bins);
        e.u64(f.phase_bins as u64);
        e.u64s(&f.samples);
        for v in [&f.mass, &f.momentum_y, &f.fluct, &f.area] {
            e.f64s(v);
        }
        // Only with `output.x_bins` > 0: other checkpoints keep their layout.
        if let Some(flow) = &f.flow {
            e.u64(flow.samples);
            for v in [&flow.mass, &flow.momentum_x, &flow.momentum_y] {
                e.f64s(v);
            }
        }
    }
    e.u64(st.samples.len() as u64);
    for s in &st.samples {
        for v in s.values() {
            e.f64(v);
        }
    }
    e.f64s(&st.heights);
    e.u64(st.frames.len() as u64);
    for fr in &st.frames {
        e.u64(fr.step);
        for v in [fr.time, fr.bottom, fr.phase] {
            e.f64(v);
        }
        for v in [&fr.x, &fr.y, &fr.vx, &fr.vy, &fr.omega] {
            e.f64s(v);
        }
    }
    for v in st.phase_seconds {
        e.f64(v);
    }
    e.f64(st.observe_seconds);

    let sum = fnv1a(&e.0);
    e.u64(sum);
    e.0
}

/// Read checkpoint bytes back into a run state for `scene`, checking that they were written by
/// this program for this scene. Returns the state and the wall time already spent, s.
pub fn decode(
    scene: &Scene,
    bytes: &[u8],
    path: &Path,
) -> Result<(RunState, f64), CheckpointError> {
    let refuse = |reason: String| CheckpointError::Refused {
        path: path.to_path_buf(),
        reason,
    };
    if bytes.len() < MAGIC.len() + 4 + 8 || &bytes[..MAGIC.len()] != MAGIC {
        return Err(refuse("not a grainbox checkpoint".into()));
    }
    let (body, tail) = bytes.split_at(bytes.len() - 8);
    let stored = u64::from_le_bytes(tail.try_into().expect("8 bytes"));
    let format = u32::from_le_bytes(bytes[16..20].try_into().expect("4 bytes"));
    if format != FORMAT {
        return Err(refuse(format!(
            "checkpoint format {format}, this program reads format {FORMAT}: delete it to start over"
        )));
    }
    if fnv1a(body) != stored {
        return Err(refuse(
            "checksum mismatch (truncated or damaged file): delete it to start over".into(),
        ));
    }
    let mut d = Dec {
        buf: body,
        pos: MAGIC.len() + 4,
    };
    let damaged = |e: String| refuse(format!("damaged checkpoint: {e}"));
    let writer = String::from_utf8_lossy(d.bytes().map_err(damaged)?).into_owned();
    if writer != program() {
        return Err(refuse(format!(
            "written by grainbox {writer}, this is grainbox {}: a different program may not \
             continue it bit for bit; rerun without --resume to start over",
            program()
        )));
    }
    let fp = d.u64().map_err(damaged)?;
    if fp != scene_fingerprint(scene) {
        return Err(refuse(
            "written for a different scene (a key that shapes the run changed since: one of \
             particles.*, contact.*, box.*, drive.*, run.* other than run.checkpoint_*, or \
             output.y_bins, output.phase_bins, output.y_max): rerun with the original values, \
             or without --resume to start over"
                .into(),
        ));
    }
    let wall = d.f64().map_err(damaged)?;
    let st = read_state(scene, &mut d).map_err(damaged)?;
    if d.pos != body.len() {
        return Err(damaged(format!("{} bytes left over", body.len() - d.pos)));
    }
    Ok((st, wall))
}

fn read_state(scene: &Scene, d: &mut Dec) -> DecResult<RunState> {
    let n = d.u64()? as usize;
    if n != scene.particles.count {
        return Err(format!(
            "{n} particles, the scene has {}",
            scene.particles.count
        ));
    }
    let id = d.u32s()?;
    if id.len() != n || id.iter().any(|&i| i as usize >= n) {
        return Err("particle numbers do not match the particle count".into());
    }
    let (radius, mass) = (d.sized(n)?, d.sized(n)?);
    let (inv_mass, inv_inertia) = (d.sized(n)?, d.sized(n)?);
    let (x, y, theta) = (d.gear(n)?, d.gear(n)?, d.gear(n)?);
    let (fx, fy, torque) = (d.sized(n)?, d.sized(n)?, d.sized(n)?);
    let particles = crate::model::state::Particles {
        id,
        radius,
        mass,
        inv_mass,
        inv_inertia,
        x,
        y,
        theta,
        fx,
        fy,
        torque,
    };
    let mut sim = protocol::assemble(scene, particles.clone());
    let mut table = SavedTable {
        skin: d.f64()?,
        start: d.u32s()?,
        nbr: d.u32s()?,
        shear: d.f64s()?,
        x_ref: d.f64s()?,
        y_ref: d.f64s()?,
        bottom: d.u32s()?,
        top: d.u32s()?,
        bottom_shear: d.f64s()?,
        top_shear: d.f64s()?,
        ..SavedTable::default()
    };
    if scene.geometry.sidewalls.on() {
        table.left = d.u32s()?;
        table.right = d.u32s()?;
        table.left_shear = d.f64s()?;
        table.right_shear = d.f64s()?;
    }
    table.builds = d.u64()?;
    let pair_me = d.f64s()?;
    let drive_start = d.opt_f64()?;
    let (time, steps) = (d.f64()?, d.u64()?);
    let (bottom_force, top_force, bottom_impulse) = (d.f64()?, d.f64()?, d.f64()?);
    let worst_overlap = (d.f64()?, d.u64()? as usize);
    let has_ledger = d.bool()?;
    let ledger = Ledger {
        plate_work: d.f64()?,
        damping: d.f64()?,
        friction: d.f64()?,
    };
    // The scene's settings (law, geometry, limits) come from the same path as a fresh run; the
    // engine checks the tables' form as it takes them.
    sim.restore(Saved {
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
        ledger: has_ledger.then_some(ledger),
    })?;

    let rest = if d.bool()? {
        Some((d.f64()?, d.bins()?))
    } else {
        None
    };
    let observer = if d.bool()? {
        let (y_rest, last_time, last_impulse) = (d.f64()?, d.f64()?, d.f64()?);
        let bins = d.bins()?;
        let phase_bins = d.u64()? as usize;
        let mut o = Observer::new(&sim, y_rest, bins.clone(), phase_bins);
        o.last_time = last_time;
        o.last_impulse = last_impulse;
        let f = &mut o.fields;
        *f = Fields {
            bins,
            phase_bins,
            samples: d.u64s()?,
            mass: d.f64s()?,
            momentum_y: d.f64s()?,
            fluct: d.f64s()?,
            area: d.f64s()?,
            flow: None,
        };
        let cells = f.bins.n * phase_bins;
        if f.samples.len() != phase_bins
            || [&f.mass, &f.momentum_y, &f.fluct, &f.area]
                .iter()
                .any(|v| v.len() != cells)
        {
            return Err("inconsistent field accumulators".into());
        }
        if scene.output.x_bins > 0 {
            let mut flow = Flow::new(scene.output.x_bins, scene.geometry.width, f.bins.n);
            flow.samples = d.u64()?;
            flow.mass = d.f64s()?;
            flow.momentum_x = d.f64s()?;
            flow.momentum_y = d.f64s()?;
            let cells = flow.x_bins * f.bins.n;
            if [&flow.mass, &flow.momentum_x, &flow.momentum_y]
                .iter()
                .any(|v| v.len() != cells)
            {
                return Err("inconsistent flow accumulators".into());
            }
            f.flow = Some(flow);
        }
        Some(o)
    } else {
        None
    };
    let count = d.len(7 * 8)?;
    let mut samples = Vec::with_capacity(count);
    for _ in 0..count {
        let mut v = [0.0; 7];
        for x in v.iter_mut() {
            *x = d.f64()?;
        }
        samples.push(Sample {
            t: v[0],
            wall_y: v[1],
            y_exp: v[2],
            v_y: v[3],
            tau: v[4],
            p_o: v[5],
            p_o_inst: v[6],
        });
    }
    let heights = d.f64s()?;
    if heights.len() != samples.len() * scene.particles.species.len() {
        return Err(format!(
            "{} species heights for {} samples of {} species",
            heights.len(),
            samples.len(),
            scene.particles.species.len()
        ));
    }
    // A frame is at least its step, three numbers and five length prefixes.
    let count = d.len(9 * 8)?;
    let mut frames = Vec::with_capacity(count);
    for _ in 0..count {
        let (step, time, bottom, phase) = (d.u64()?, d.f64()?, d.f64()?, d.f64()?);
        frames.push(crate::run::snapshot::Frame {
            step,
            time,
            bottom,
            phase,
            x: d.sized(n)?,
            y: d.sized(n)?,
            vx: d.sized(n)?,
            vy: d.sized(n)?,
            omega: d.sized(n)?,
        });
    }
    let phase_seconds = [d.f64()?, d.f64()?, d.f64()?];
    let observe_seconds = d.f64()?;
    Ok(RunState {
        sim,
        rest,
        observer,
        samples,
        heights,
        frames,
        phase_seconds,
        observe_seconds,
    })
}

/// Write `bytes` to `path` atomically: a temporary file beside it, fsync, rename, fsync of the
/// directory. A crash at any moment leaves either the old checkpoint or the new one.
pub fn save(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    let io = |what: &'static str| {
        move |source| CheckpointError::Io {
            path: path.to_path_buf(),
            what,
            source,
        }
    };
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp).map_err(io("cannot create"))?;
        f.write_all(bytes).map_err(io("cannot write"))?;
        f.sync_all().map_err(io("cannot sync"))?;
        std::fs::rename(&tmp, path).map_err(io("cannot rename into place"))?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            // Make the rename itself durable; not every file system lets a directory be synced.
            if let Ok(d) = std::fs::File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Read the checkpoint at `path` for `scene` (see [`decode`]).
pub fn load(scene: &Scene, path: &Path) -> Result<(RunState, f64), CheckpointError> {
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io {
        path: path.to_path_buf(),
        what: "cannot read",
        source,
    })?;
    decode(scene, &bytes, path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::config::Origin;

    /// Each schema key, changed to another valid value, changes the fingerprint exactly when it
    /// shapes the trajectory or the stored grid ([`scene_fingerprint`]'s list): the output
    /// path, the checkpoint cadence and the theory constants do not. Every key of the schema
    /// must be listed here, so a new key forces the same decision in this test.
    #[test]
    fn fingerprint_covers_exactly_the_trajectory_keys() {
        let base = include_str!("../../configs/quick.toml");
        let scene = |sets: &[&str]| {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            Scene::from_toml(base, Origin::File("quick.toml".into()), &sets)
                .unwrap_or_else(|e| panic!("{e}"))
        };
        let fp0 = scene_fingerprint(&scene(&[]));
        // (key, another valid value, whether it changes the fingerprint)
        let cases: &[(&str, &str, bool)] = &[
            ("particles.count", "101", true),
            ("particles.density", "0.11", true),
            ("particles.radius.mean", "0.101", true),
            ("particles.radius.std", "0.021", true),
            ("particles.radius.min", "0.051", true),
            ("particles.radius.max", "0.151", true),
            ("particles.initial", "(below)", true),
            ("particles.species", "(below)", true),
            ("contact.law", "\"hertz-mindlin\"", true),
            ("contact.k_n", "1.1e5", true),
            ("contact.k_s", "0.9e5", true),
            ("contact.gamma_n", "201", true),
            ("contact.mu", "0.3", true),
            ("contact.shear_truncation", "false", true),
            ("contact.onset_correction", "true", true),
            // A restitution given by --set replaces the file's γ_n.
            ("contact.restitution", "0.9", true),
            ("contact.wall.k_n", "2e5", true),
            ("contact.wall.k_s", "0.9e5", true),
            ("contact.wall.gamma_n", "201", true),
            ("contact.wall.mu", "0.3", true),
            ("contact.wall.restitution", "0.9", true),
            ("box.width", "1.1", true),
            ("box.height", "1.1e4", true),
            ("box.gravity", "980", true),
            ("box.sidewalls", "true", true),
            ("box.sidewalls_move", "(below)", true),
            ("drive.amplitude", "0.011", true),
            ("drive.frequency", "101", true),
            ("drive.phase", "0.5", true),
            ("drive.waveform", "(below)", true),
            ("drive.harmonics", "(below)", true),
            ("drive.tap_every", "(below)", true),
            ("run.dt", "4e-6", true),
            ("run.tolerance", "1e-2", false),
            ("run.seed", "2", true),
            ("run.relax_steps", "40001", true),
            ("run.warmup_cycles", "6", true),
            ("run.measure_cycles", "21", true),
            ("run.samples_per_cycle", "50", true),
            ("run.skin", "0.05", true),
            ("run.integrator", "\"verlet\"", true),
            ("run.max_overlap", "0.4", true),
            ("run.checkpoint_every", "3", false),
            ("run.checkpoint_minutes", "1.5", false),
            ("output.path", "/elsewhere/./x.h5", false),
            ("output.y_bins", "20", true),
            ("output.phase_bins", "50", true),
            ("output.x_bins", "8", true),
            ("output.y_max", "3.0", true),
            ("output.final_state", "\"/tmp/final.csv\"", false),
            // The frames taken are part of the checkpointed state.
            ("output.snapshot_every", "0.5", true),
            ("output.snapshot_from", "1", true),
            ("output.snapshot_cycles", "2", true),
            ("theory.t", "2", false),
            ("theory.q", "2", false),
            ("theory.r", "2", false),
            ("theory.gamma", "0.5", false),
            ("theory.e_w", "0.8", false),
            ("theory.a", "2", false),
        ];
        let keys: Vec<&str> = crate::scene::config::schema_keys().collect();
        let listed: Vec<&str> = cases.iter().map(|c| c.0).collect();
        assert_eq!(listed, keys, "every schema key, in schema order");
        for (key, value, changes) in cases {
            if *value == "(below)" {
                continue;
            }
            let fp = scene_fingerprint(&scene(&[&format!("{key}={value}")]));
            assert_eq!(fp != fp0, *changes, "{key} = {value}");
        }
        // The waveform and its keys: each taps interval and harmonic its own trajectory.
        let taps = |every: u32| {
            scene_fingerprint(&scene(&[
                "drive.waveform=\"taps\"",
                &format!("drive.tap_every={every}"),
            ]))
        };
        let harmonics = |rows: &str| {
            let text = base.replace(
                "amplitude = 0.01",
                &format!("waveform = \"harmonics\"\nharmonics = {rows}\n#"),
            );
            let s = Scene::from_toml(&text, Origin::File("quick.toml".into()), &[])
                .unwrap_or_else(|e| panic!("{e}"));
            scene_fingerprint(&s)
        };
        let all = [
            fp0,
            taps(2),
            taps(3),
            harmonics("[[1, 0.01, 0]]"),
            harmonics("[[1, 0.01, 0], [2, 0.001, 0]]"),
            harmonics("[[1, 0.01, 0], [2, 0.001, 0.1]]"),
        ];
        for i in 0..all.len() {
            for j in 0..i {
                assert_ne!(all[i], all[j], "drives {i} and {j}");
            }
        }
        // Moving sidewalls are another trajectory than fixed ones.
        let walls = |moving: &str| {
            scene_fingerprint(&scene(&[
                "box.sidewalls=true",
                &format!("box.sidewalls_move={moving}"),
            ]))
        };
        assert_ne!(walls("true"), walls("false"));
        assert_ne!(walls("false"), fp0);
        // Spelling does not matter: an integer for a float, a default written out, --out.
        let same = scene(&["contact.k_n=100000", "run.seed=1", "output.y_max=0"]);
        assert_eq!(scene_fingerprint(&same), fp0);
        let moved = scene(&[]).with_output_path("/tmp/other/run.h5".into());
        assert_eq!(scene_fingerprint(&moved), fp0);

        // particles.initial: the state's values count, not the file's name.
        let dir = std::env::temp_dir().join(format!("grainbox-fp-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let from = |name: &str, vx: &str| {
            let file = dir.join(name);
            let text = format!("x,y,radius,vx\n0.2,0.5,0.1,{vx}\n0.6,0.5,0.1,0\n");
            std::fs::write(&file, text).unwrap();
            let mut t: toml::Table = base.parse().unwrap();
            let mut particles = toml::Table::new();
            particles.insert("density".into(), 0.1.into());
            particles.insert("initial".into(), file.display().to_string().into());
            t.insert("particles".into(), particles.into());
            let toml = toml::to_string(&t).unwrap();
            scene_fingerprint(
                &Scene::from_toml(&toml, Origin::File("initial.toml".into()), &[])
                    .unwrap_or_else(|e| panic!("{e}")),
            )
        };
        let (a, same, b) = (from("a.csv", "1"), from("c.csv", "1"), from("b.csv", "2"));
        assert_eq!(a, same, "the same state from another file");
        assert_ne!(a, b, "a different state");
        let _ = std::fs::remove_dir_all(&dir);

        // particles.species: each species' name, count, density and radii count.
        let mixture = |second: &str| {
            let mut t: toml::Table = base.parse().unwrap();
            let text = format!(
                "[[species]]\ncount = 50\ndensity = 0.1\nradius = 0.1\n[[species]]\n{second}\n"
            );
            t.insert(
                "particles".into(),
                text.parse::<toml::Table>().unwrap().into(),
            );
            let toml = toml::to_string(&t).unwrap();
            scene_fingerprint(
                &Scene::from_toml(&toml, Origin::File("mixture.toml".into()), &[])
                    .unwrap_or_else(|e| panic!("{e}")),
            )
        };
        let two = "count = 50\ndensity = 0.2\nradius = 0.1";
        let m0 = mixture(two);
        assert_ne!(m0, fp0);
        assert_eq!(m0, mixture(two), "the same mixture");
        for other in [
            "count = 51\ndensity = 0.2\nradius = 0.1",
            "count = 50\ndensity = 0.3\nradius = 0.1",
            "count = 50\ndensity = 0.2\nradius = 0.11",
            "count = 50\ndensity = 0.2\nradius = 0.1\nname = \"b\"",
        ] {
            assert_ne!(mixture(other), m0, "{other}");
        }
    }

    /// A checkpoint from another build (here: its program string altered, checksum recomputed so
    /// that only the version differs) is refused, naming both versions.
    #[test]
    fn another_program_version_is_refused() {
        let scene = Scene::from_toml(
            include_str!("../../configs/quick.toml"),
            Origin::File("quick.toml".into()),
            &[],
        )
        .unwrap();
        let sim = protocol::build(&scene).unwrap();
        let mut bytes = encode(&scene, &RunState::fresh(sim), 0.0);
        let at = MAGIC.len() + 4 + 8; // the program string's first byte
        bytes[at] ^= 1;
        let n = bytes.len() - 8;
        let sum = fnv1a(&bytes[..n]);
        bytes[n..].copy_from_slice(&sum.to_le_bytes());
        let e = decode(&scene, &bytes, Path::new("x.ckpt"))
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("written by grainbox") && e.contains(crate::VERSION),
            "{e}"
        );
    }
}
