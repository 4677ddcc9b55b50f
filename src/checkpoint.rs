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

use crate::config::Scene;
use crate::integrate::Gear;
use crate::observe::{Bins, Fields, Observer, Sample};
use crate::protocol::{self, RunState};
use crate::simulation::Ledger;

/// First bytes of every checkpoint file.
const MAGIC: &[u8; 16] = b"grainbox-ckpt\0\0\0";
/// Version of the layout below; bump on any change.
const FORMAT: u32 = 1;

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

/// Fingerprint of what determines a run's trajectory: the validated scene, not the TOML text
/// (a comment edited between kill and resume does not matter).
pub fn scene_fingerprint(scene: &Scene) -> u64 {
    let mut s = scene.clone();
    s.effective_toml.clear();
    fnv1a(format!("{s:?}").as_bytes())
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
        let mut g = Gear::zeros(0);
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

    let sim = &st.sim;
    let p = &sim.p;
    e.u64(p.len() as u64);
    for v in [&p.radius, &p.mass, &p.inv_mass, &p.inv_inertia] {
        e.f64s(v);
    }
    for g in [&p.x, &p.y, &p.theta] {
        e.gear(g);
    }
    for v in [&p.fx, &p.fy, &p.torque] {
        e.f64s(v);
    }
    let nb = &sim.nb;
    e.f64(nb.skin);
    e.u32s(&nb.start);
    e.u32s(&nb.nbr);
    e.f64s(&nb.shear);
    e.f64s(&nb.x_ref);
    e.f64s(&nb.y_ref);
    e.u32s(&nb.bottom);
    e.u32s(&nb.top);
    e.f64s(&nb.bottom_shear);
    e.f64s(&nb.top_shear);
    e.u64(nb.builds);
    e.f64s(&sim.pair_me);
    e.opt_f64(sim.plates.drive_start);
    e.f64(sim.time);
    e.u64(sim.steps);
    e.f64(sim.bottom_force);
    e.f64(sim.top_force);
    e.f64(sim.bottom_impulse);
    e.f64(sim.worst_overlap.0);
    e.u64(sim.worst_overlap.1 as u64);
    e.bool(sim.ledger.is_some());
    let l = sim.ledger.unwrap_or_default();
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
    }
    e.u64(st.samples.len() as u64);
    for s in &st.samples {
        for v in s.values() {
            e.f64(v);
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
            "written for a different scene (config or --set values changed since): rerun with \
             the original config, or without --resume to start over"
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
    let (radius, mass) = (d.sized(n)?, d.sized(n)?);
    let (inv_mass, inv_inertia) = (d.sized(n)?, d.sized(n)?);
    let (x, y, theta) = (d.gear(n)?, d.gear(n)?, d.gear(n)?);
    let (fx, fy, torque) = (d.sized(n)?, d.sized(n)?, d.sized(n)?);
    let particles = crate::state::Particles {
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
    // The scene's settings (law, geometry, limits) come from the same path as a fresh run.
    let mut sim = protocol::assemble(scene, particles.clone());
    sim.p = particles;
    let nb = &mut sim.nb;
    nb.skin = d.f64()?;
    nb.start = d.u32s()?;
    nb.nbr = d.u32s()?;
    nb.shear = d.f64s()?;
    nb.x_ref = d.f64s()?;
    nb.y_ref = d.f64s()?;
    nb.bottom = d.u32s()?;
    nb.top = d.u32s()?;
    nb.bottom_shear = d.f64s()?;
    nb.top_shear = d.f64s()?;
    nb.builds = d.u64()?;
    nb.verified = crate::neighbor::Verified(None);
    sim.pair_me = d.f64s()?;
    let pairs = nb.nbr.len();
    let rows_ok = nb.start.len() == n + 1
        && nb.start.windows(2).all(|w| w[0] <= w[1])
        && nb.start.last().is_some_and(|&e| e as usize == pairs);
    if !rows_ok
        || nb.shear.len() != pairs
        || sim.pair_me.len() != pairs
        || nb
            .nbr
            .iter()
            .chain(&nb.bottom)
            .chain(&nb.top)
            .any(|&j| j as usize >= n)
        || [&nb.x_ref, &nb.y_ref, &nb.bottom_shear, &nb.top_shear]
            .iter()
            .any(|v| v.len() != n)
    {
        return Err("inconsistent neighbour tables".into());
    }
    // The images follow from the build's positions (`x_ref`), so they are not stored.
    sim.update_pair_shifts();
    sim.plates.drive_start = d.opt_f64()?;
    sim.time = d.f64()?;
    sim.steps = d.u64()?;
    sim.bottom_force = d.f64()?;
    sim.top_force = d.f64()?;
    sim.bottom_impulse = d.f64()?;
    sim.worst_overlap = (d.f64()?, d.u64()? as usize);
    let has_ledger = d.bool()?;
    let ledger = Ledger {
        plate_work: d.f64()?,
        damping: d.f64()?,
        friction: d.f64()?,
    };
    sim.ledger = has_ledger.then_some(ledger);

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
        };
        let cells = f.bins.n * phase_bins;
        if f.samples.len() != phase_bins
            || [&f.mass, &f.momentum_y, &f.fluct, &f.area]
                .iter()
                .any(|v| v.len() != cells)
        {
            return Err("inconsistent field accumulators".into());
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
    let phase_seconds = [d.f64()?, d.f64()?, d.f64()?];
    let observe_seconds = d.f64()?;
    Ok(RunState {
        sim,
        rest,
        observer,
        samples,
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
    use crate::config::Origin;

    /// A checkpoint from another build (here: its program string altered, checksum recomputed so
    /// that only the version differs) is refused, naming both versions.
    #[test]
    fn another_program_version_is_refused() {
        let scene = Scene::from_toml(
            include_str!("../configs/quick.toml"),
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
