//! TOML run description → validated [`Scene`].
//!
//! The file is parsed once into a `toml::Table`, `--set KEY=VALUE` overrides are applied by dotted
//! path, and every key is then read, type-checked and range-checked here. The engine only ever sees
//! a [`Scene`]; every rejection is a [`ConfigError`] whose one-line message names where the value
//! came from (the file or `--set`), the key and the value. Units are CGS throughout.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// Where a key's value came from, for error messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    /// The TOML file at this path.
    File(String),
    /// A `--set KEY=VALUE` override on the command line.
    Set,
    /// The built-in default.
    Default,
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Origin::File(p) => write!(f, "{p}"),
            Origin::Set => write!(f, "--set"),
            Origin::Default => write!(f, "default"),
        }
    }
}

/// A rejected configuration: one line, naming the origin, key and value.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{origin}: {key} = {value}: {reason}")]
pub struct ConfigError {
    /// File path, `--set` or `default`.
    pub origin: Origin,
    /// Dotted key, e.g. `contact.k_n` (empty for whole-file errors).
    pub key: String,
    /// The offending value as written (TOML syntax).
    pub value: String,
    /// Why it was refused and, where useful, what is accepted.
    pub reason: String,
}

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

/// `[particles]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Particles {
    /// Number of disks N.
    pub count: usize,
    /// Areal density, g/cm² (disk mass m = density·π·a²).
    pub density: f64,
    /// Radius distribution.
    pub radius: RadiusDist,
}

/// `[contact]`: the Cundall–Strack law's constants (paper eqs. fn, fs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactParams {
    /// Normal spring constant k_n, dyn/cm.
    pub k_n: f64,
    /// Tangential spring constant k_s, dyn/cm.
    pub k_s: f64,
    /// Normal damping γ_n, 1/s (multiplied by the effective mass).
    pub gamma_n: f64,
    /// Coulomb friction coefficient μ (dimensionless).
    pub mu: f64,
    /// Truncate the shear spring at μ|F_n|/k_s while sliding (Cundall–Strack; default true).
    pub shear_truncation: bool,
    /// Correct the normal force for the partial step at each end of a contact (default false:
    /// the paper's law as written).
    pub onset_correction: bool,
}

/// `[box]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxGeom {
    /// Periodic width W, cm.
    pub width: f64,
    /// Plate separation H, cm (top plate at H + y_b(t)).
    pub height: f64,
    /// Gravitational acceleration g, cm/s² (acts in −y).
    pub gravity: f64,
}

/// `[drive]`: bottom plate y_b(t) = A sin(2π f t).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    /// Amplitude A, cm.
    pub amplitude: f64,
    /// Frequency f, Hz.
    pub frequency: f64,
}

/// `[run]`: time step and protocol.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunParams {
    /// Time step, s.
    pub dt: f64,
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
    /// by measurement (BENCHMARKS.md: 9.6 % fewer instructions per vibrating step than 0.02 cm
    /// at N = 1,000, the rebuilds being rarer).
    pub skin: f64,
    /// Time integrator (`"gear5"`, the paper's, or `"verlet"`).
    pub integrator: crate::simulation::Integrator,
    /// Overlap, as a fraction of the smaller radius, at which the run stops as unphysical.
    pub max_overlap: f64,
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
    /// Top of the field grid, cm above y = 0; `None` = twice the bed top at rest.
    pub y_max: Option<f64>,
}

/// A validated scene: everything the engine and the observers need, with units.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Particle population.
    pub particles: Particles,
    /// Contact law constants.
    pub contact: ContactParams,
    /// Box geometry and gravity.
    pub geometry: BoxGeom,
    /// Plate drive.
    pub drive: Drive,
    /// Time stepping and protocol.
    pub run: RunParams,
    /// Output settings.
    pub output: OutputParams,
    /// The effective TOML text (file with overrides applied), stored as provenance.
    pub effective_toml: String,
}

/// The schema: every accepted key, its type and its default (`None` = required).
const SCHEMA: &[(&str, Kind, Option<&str>)] = &[
    ("particles.count", Kind::Int, None),
    ("particles.density", Kind::Float, None),
    ("particles.radius.mean", Kind::Float, None),
    ("particles.radius.std", Kind::Float, None),
    ("particles.radius.min", Kind::Float, None),
    ("particles.radius.max", Kind::Float, None),
    ("contact.k_n", Kind::Float, None),
    ("contact.k_s", Kind::Float, None),
    ("contact.gamma_n", Kind::Float, None),
    ("contact.mu", Kind::Float, None),
    ("contact.shear_truncation", Kind::Bool, Some("true")),
    ("contact.onset_correction", Kind::Bool, Some("false")),
    ("box.width", Kind::Float, None),
    ("box.height", Kind::Float, None),
    ("box.gravity", Kind::Float, Some("981.0")),
    ("drive.amplitude", Kind::Float, None),
    ("drive.frequency", Kind::Float, None),
    ("run.dt", Kind::Float, None),
    ("run.seed", Kind::Int, Some("1")),
    ("run.relax_steps", Kind::Int, None),
    ("run.warmup_cycles", Kind::Int, None),
    ("run.measure_cycles", Kind::Int, None),
    ("run.samples_per_cycle", Kind::Int, Some("100")),
    ("run.skin", Kind::Float, Some("0.04")),
    ("run.integrator", Kind::Str, Some("\"gear5\"")),
    ("run.max_overlap", Kind::Float, Some("0.5")),
    ("output.path", Kind::Str, None),
    ("output.y_bins", Kind::Int, Some("40")),
    ("output.phase_bins", Kind::Int, Some("100")),
    ("output.y_max", Kind::Float, Some("0.0")),
];

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Int,
    Float,
    Bool,
    Str,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Int => "an integer",
            Kind::Float => "a number",
            Kind::Bool => "true or false",
            Kind::Str => "a string",
        }
    }
}

/// A TOML table plus the origin of every leaf, so messages can say which source set a key.
struct Sourced {
    table: toml::Table,
    origins: BTreeMap<String, Origin>,
}

fn leaf_paths(prefix: &str, t: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in t {
        let p = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(sub) => leaf_paths(&p, sub, out),
            _ => out.push((p, v.clone())),
        }
    }
}

/// Parse one `--set` value: TOML syntax first (numbers, booleans, quoted strings), a bare word
/// otherwise (so `--set output.path=out/x.h5` needs no quotes).
fn parse_set_value(raw: &str) -> toml::Value {
    let doc = format!("v = {raw}");
    match doc.parse::<toml::Table>() {
        Ok(t) => t
            .get("v")
            .cloned()
            .unwrap_or(toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

fn set_path(
    table: &mut toml::Table,
    key: &str,
    value: toml::Value,
    raw: &str,
) -> Result<(), ConfigError> {
    let parts: Vec<&str> = key.split('.').collect();
    let err = |reason: &str| ConfigError {
        origin: Origin::Set,
        key: key.to_string(),
        value: raw.to_string(),
        reason: reason.to_string(),
    };
    if parts.iter().any(|p| p.is_empty()) {
        return Err(err(
            "malformed key (expected a dotted path such as contact.k_n)",
        ));
    }
    let mut cur = table;
    for p in &parts[..parts.len() - 1] {
        let entry = cur
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = match entry {
            toml::Value::Table(t) => t,
            _ => return Err(err(&format!("`{p}` is a value, not a table"))),
        };
    }
    cur.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

impl Sourced {
    fn from_text(text: &str, origin: Origin) -> Result<Self, ConfigError> {
        let table = text.parse::<toml::Table>().map_err(|e| ConfigError {
            origin: origin.clone(),
            key: String::new(),
            value: String::from("<file>"),
            reason: format!(
                "not valid TOML: {}",
                e.to_string().lines().next().unwrap_or("parse error")
            ),
        })?;
        let mut leaves = Vec::new();
        leaf_paths("", &table, &mut leaves);
        let origins = leaves
            .into_iter()
            .map(|(k, _)| (k, origin.clone()))
            .collect();
        Ok(Sourced { table, origins })
    }

    fn apply_set(&mut self, kv: &str) -> Result<(), ConfigError> {
        let (key, raw) = kv.split_once('=').ok_or_else(|| ConfigError {
            origin: Origin::Set,
            key: kv.to_string(),
            value: String::new(),
            reason: "expected KEY=VALUE".into(),
        })?;
        let key = key.trim();
        let raw = raw.trim();
        set_path(&mut self.table, key, parse_set_value(raw), raw)?;
        self.origins.insert(key.to_string(), Origin::Set);
        Ok(())
    }

    fn lookup(&self, key: &str) -> Option<&toml::Value> {
        let mut cur = &self.table;
        let parts: Vec<&str> = key.split('.').collect();
        for p in &parts[..parts.len() - 1] {
            cur = cur.get(*p)?.as_table()?;
        }
        cur.get(parts[parts.len() - 1])
    }

    fn origin(&self, key: &str) -> Origin {
        self.origins.get(key).cloned().unwrap_or(Origin::Default)
    }
}

/// Typed access with one-line errors; collects each value once.
struct Reader<'a> {
    src: &'a Sourced,
}

impl Reader<'_> {
    fn raw(&self, key: &str) -> Result<(toml::Value, Origin), ConfigError> {
        let (_, _, default) = SCHEMA
            .iter()
            .find(|(k, _, _)| *k == key)
            .expect("key is in SCHEMA");
        match self.src.lookup(key) {
            Some(v) => Ok((v.clone(), self.src.origin(key))),
            None => match default {
                Some(d) => Ok((parse_set_value(d), Origin::Default)),
                None => Err(ConfigError {
                    origin: self.first_origin(),
                    key: key.into(),
                    value: "<missing>".into(),
                    reason: "required key is missing".into(),
                }),
            },
        }
    }

    fn first_origin(&self) -> Origin {
        self.src
            .origins
            .values()
            .find(|o| matches!(o, Origin::File(_)))
            .cloned()
            .unwrap_or(Origin::Set)
    }

    fn bad(&self, key: &str, v: &toml::Value, o: Origin, reason: impl Into<String>) -> ConfigError {
        ConfigError {
            origin: o,
            key: key.into(),
            value: v.to_string(),
            reason: reason.into(),
        }
    }

    fn f64(&self, key: &str) -> Result<(f64, toml::Value, Origin), ConfigError> {
        let (v, o) = self.raw(key)?;
        let x = match &v {
            toml::Value::Float(x) => *x,
            toml::Value::Integer(i) => *i as f64,
            _ => return Err(self.bad(key, &v, o, "expected a number")),
        };
        if !x.is_finite() {
            return Err(self.bad(key, &v, o, "must be a finite number"));
        }
        Ok((x, v, o))
    }

    fn positive(&self, key: &str) -> Result<f64, ConfigError> {
        let (x, v, o) = self.f64(key)?;
        if x <= 0.0 {
            return Err(self.bad(key, &v, o, "must be > 0"));
        }
        Ok(x)
    }

    fn non_negative(&self, key: &str) -> Result<f64, ConfigError> {
        let (x, v, o) = self.f64(key)?;
        if x < 0.0 {
            return Err(self.bad(key, &v, o, "must be >= 0"));
        }
        Ok(x)
    }

    fn int(&self, key: &str, min: u64, max: u64) -> Result<u64, ConfigError> {
        let (v, o) = self.raw(key)?;
        let i = match &v {
            toml::Value::Integer(i) => *i,
            _ => return Err(self.bad(key, &v, o, "expected an integer")),
        };
        if i < 0 || (i as u64) < min || (i as u64) > max {
            return Err(self.bad(key, &v, o, format!("must be an integer in [{min}, {max}]")));
        }
        Ok(i as u64)
    }

    fn bool(&self, key: &str) -> Result<bool, ConfigError> {
        let (v, o) = self.raw(key)?;
        v.as_bool()
            .ok_or_else(|| self.bad(key, &v, o, "expected true or false"))
    }

    fn string(&self, key: &str) -> Result<String, ConfigError> {
        let (v, o) = self.raw(key)?;
        match v.as_str() {
            Some(s) if !s.is_empty() => Ok(s.to_string()),
            _ => Err(self.bad(key, &v, o, "expected a non-empty string")),
        }
    }
}

/// Largest particle count accepted (memory and insertion time stay reasonable on a workstation).
pub const MAX_PARTICLES: u64 = 10_000_000;

impl Scene {
    /// Read `path`, apply `--set` overrides (`KEY=VALUE`, dotted keys) and validate.
    pub fn load(path: &Path, sets: &[String]) -> Result<Scene, ConfigError> {
        let origin = Origin::File(path.display().to_string());
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            origin: origin.clone(),
            key: String::new(),
            value: "<file>".into(),
            reason: format!("cannot read: {e}"),
        })?;
        Scene::from_toml(&text, origin, sets)
    }

    /// Validate TOML text (with `--set` overrides) into a scene. `origin` names the text in errors.
    pub fn from_toml(text: &str, origin: Origin, sets: &[String]) -> Result<Scene, ConfigError> {
        let mut src = Sourced::from_text(text, origin)?;
        for kv in sets {
            src.apply_set(kv)?;
        }
        // Unknown keys and wrong table shapes first: a typo must never be silently ignored.
        let mut leaves = Vec::new();
        leaf_paths("", &src.table, &mut leaves);
        for (key, v) in &leaves {
            match SCHEMA.iter().find(|(k, _, _)| k == key) {
                None => {
                    let section = key.rsplit_once('.').map(|(s, _)| s).unwrap_or("");
                    let known: Vec<&str> = SCHEMA
                        .iter()
                        .filter(|(k, _, _)| k.rsplit_once('.').map(|(s, _)| s) == Some(section))
                        .map(|(k, _, _)| *k)
                        .collect();
                    let hint = if known.is_empty() {
                        "unknown key (no such section)".to_string()
                    } else {
                        format!("unknown key; known keys here: {}", known.join(", "))
                    };
                    return Err(ConfigError {
                        origin: src.origin(key),
                        key: key.clone(),
                        value: v.to_string(),
                        reason: hint,
                    });
                }
                Some((_, kind, _)) => {
                    let ok = match kind {
                        Kind::Int => v.is_integer(),
                        Kind::Float => v.is_float() || v.is_integer(),
                        Kind::Bool => v.is_bool(),
                        Kind::Str => v.is_str(),
                    };
                    if !ok {
                        return Err(ConfigError {
                            origin: src.origin(key),
                            key: key.clone(),
                            value: v.to_string(),
                            reason: format!("expected {}", kind.name()),
                        });
                    }
                }
            }
        }
        // A section written as a value (e.g. `box = 3`) hides its keys: report it by name.
        for (key, _, _) in SCHEMA {
            let mut prefix = String::new();
            for part in key.split('.').take(key.split('.').count() - 1) {
                if !prefix.is_empty() {
                    prefix.push('.');
                }
                prefix.push_str(part);
                if let Some(v) = src.lookup(&prefix) {
                    if !v.is_table() {
                        return Err(ConfigError {
                            origin: src.origin(&prefix),
                            key: prefix.clone(),
                            value: v.to_string(),
                            reason: "expected a table".into(),
                        });
                    }
                }
            }
        }

        let r = Reader { src: &src };
        let count = r.int("particles.count", 1, MAX_PARTICLES)? as usize;
        let density = r.positive("particles.density")?;
        let mean = r.positive("particles.radius.mean")?;
        let std = r.non_negative("particles.radius.std")?;
        let min = r.positive("particles.radius.min")?;
        let max = r.positive("particles.radius.max")?;
        if min > max {
            let (_, v, o) = r.f64("particles.radius.min")?;
            return Err(r.bad(
                "particles.radius.min",
                &v,
                o,
                format!("must not exceed particles.radius.max = {max}"),
            ));
        }
        let radius = RadiusDist {
            mean,
            std,
            min,
            max,
        };
        if let Err(reason) = radius.check_mass() {
            let (_, v, o) = r.f64("particles.radius.mean")?;
            return Err(r.bad("particles.radius.mean", &v, o, reason));
        }
        let contact = ContactParams {
            k_n: r.positive("contact.k_n")?,
            k_s: r.non_negative("contact.k_s")?,
            gamma_n: r.non_negative("contact.gamma_n")?,
            mu: r.non_negative("contact.mu")?,
            shear_truncation: r.bool("contact.shear_truncation")?,
            onset_correction: r.bool("contact.onset_correction")?,
        };
        let geometry = BoxGeom {
            width: r.positive("box.width")?,
            height: r.positive("box.height")?,
            gravity: r.non_negative("box.gravity")?,
        };
        let drive = Drive {
            amplitude: r.non_negative("drive.amplitude")?,
            frequency: r.positive("drive.frequency")?,
        };
        let run = RunParams {
            dt: r.positive("run.dt")?,
            seed: r.int("run.seed", 0, i64::MAX as u64)?,
            relax_steps: r.int("run.relax_steps", 0, 1 << 40)?,
            warmup_cycles: r.int("run.warmup_cycles", 0, 1 << 30)?,
            measure_cycles: r.int("run.measure_cycles", 1, 1 << 30)?,
            samples_per_cycle: r.int("run.samples_per_cycle", 1, 1 << 20)?,
            skin: r.positive("run.skin")?,
            integrator: match r.string("run.integrator")?.as_str() {
                "gear5" => crate::simulation::Integrator::Gear5,
                "verlet" => crate::simulation::Integrator::VelocityVerlet,
                _ => {
                    let (v, o) = r.raw("run.integrator")?;
                    return Err(r.bad("run.integrator", &v, o, "expected \"gear5\" or \"verlet\""));
                }
            },
            max_overlap: r.positive("run.max_overlap")?,
        };
        let y_max = r.non_negative("output.y_max")?;
        let output = OutputParams {
            path: PathBuf::from(r.string("output.path")?),
            y_bins: r.int("output.y_bins", 0, 1 << 16)? as usize,
            phase_bins: r.int("output.phase_bins", 1, 1 << 16)? as usize,
            y_max: (y_max > 0.0).then_some(y_max),
        };

        // Cross-key checks: geometry the engine relies on.
        let cell = 2.0 * max + run.skin;
        if geometry.width < 2.0 * cell {
            let (_, v, o) = r.f64("box.width")?;
            return Err(r.bad(
                "box.width",
                &v,
                o,
                format!(
                    "must be at least 2*(2*radius.max + run.skin) = {:.4} cm so each pair has one periodic image",
                    2.0 * cell
                ),
            ));
        }
        if run.skin > 2.0 * max {
            let (_, v, o) = r.f64("run.skin")?;
            return Err(r.bad(
                "run.skin",
                &v,
                o,
                format!("must not exceed 2*radius.max = {}", 2.0 * max),
            ));
        }
        if 2.0 * drive.amplitude >= geometry.height {
            let (_, v, o) = r.f64("drive.amplitude")?;
            return Err(r.bad(
                "drive.amplitude",
                &v,
                o,
                format!("2A must be smaller than box.height = {}", geometry.height),
            ));
        }
        let steps_per_sample = 1.0 / (drive.frequency * run.samples_per_cycle as f64 * run.dt);
        if steps_per_sample < 1.0 {
            let (v, o) = r.raw("run.samples_per_cycle")?;
            return Err(r.bad(
                "run.samples_per_cycle",
                &v,
                o,
                format!(
                    "one sample every {:.3} steps: needs at least one step per sample (lower it or run.dt)",
                    steps_per_sample
                ),
            ));
        }
        let band = crate::protocol::insertion_band_height(count, &radius, geometry.width);
        if band + 4.0 * max + drive.amplitude >= geometry.height {
            let (_, v, o) = r.f64("box.height")?;
            return Err(r.bad(
                "box.height",
                &v,
                o,
                format!(
                    "the bed cannot be inserted: the insertion band needs {:.4} cm of height",
                    band + 4.0 * max + drive.amplitude
                ),
            ));
        }

        let effective_toml = toml::to_string(&src.table).unwrap_or_else(|_| text.to_string());
        Ok(Scene {
            particles: Particles {
                count,
                density,
                radius,
            },
            contact,
            geometry,
            drive,
            run,
            output,
            effective_toml,
        })
    }

    /// Override the output path (the CLI's `--out`).
    pub fn with_output_path(mut self, path: PathBuf) -> Scene {
        self.output.path = path;
        if let Ok(mut t) = self.effective_toml.parse::<toml::Table>() {
            if let Some(toml::Value::Table(o)) = t.get_mut("output") {
                o.insert(
                    "path".into(),
                    toml::Value::String(path_string(&self.output.path)),
                );
            }
            if let Ok(s) = toml::to_string(&t) {
                self.effective_toml = s;
            }
        }
        self
    }
}

fn path_string(p: &Path) -> String {
    p.display().to_string()
}

impl RadiusDist {
    /// Probability mass of the Gaussian inside `[min, max]`; refuse intervals with essentially none
    /// (resampling would not terminate in practice).
    pub fn check_mass(&self) -> Result<(), String> {
        if self.std == 0.0 {
            if self.mean < self.min || self.mean > self.max {
                return Err(format!(
                    "monodisperse radius {} lies outside [min, max] = [{}, {}]",
                    self.mean, self.min, self.max
                ));
            }
            return Ok(());
        }
        let p = normal_cdf((self.max - self.mean) / self.std)
            - normal_cdf((self.min - self.mean) / self.std);
        if p < 1e-4 {
            return Err(format!(
                "the Gaussian (std {}) has probability {p:.2e} inside [min, max] = [{}, {}]",
                self.std, self.min, self.max
            ));
        }
        Ok(())
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = include_str!("../configs/quick.toml");

    fn load(sets: &[&str]) -> Result<Scene, ConfigError> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Scene::from_toml(BASE, Origin::File("quick.toml".into()), &sets)
    }

    #[test]
    fn quick_config_is_valid() {
        let s = load(&[]).unwrap();
        assert_eq!(s.particles.count, 100);
        assert!(s.contact.shear_truncation);
    }

    #[test]
    fn set_overrides_and_is_validated() {
        let s = load(&["drive.amplitude=0.03", "run.seed=7"]).unwrap();
        assert_eq!(s.drive.amplitude, 0.03);
        assert_eq!(s.run.seed, 7);
        assert!(s.effective_toml.contains("0.03"));
        let e = load(&["contact.k_n=-1"]).unwrap_err();
        assert_eq!(e.origin, Origin::Set);
        assert_eq!(e.key, "contact.k_n");
        assert!(e.to_string().contains("contact.k_n = -1"), "{e}");
    }

    #[test]
    fn errors_name_file_key_value() {
        let e = load(&["contact.k_nn=3"]).unwrap_err();
        assert!(e.to_string().contains("contact.k_nn"), "{e}");
        let e = load(&["particles.radius.min=0.5"]).unwrap_err();
        assert_eq!(e.key, "particles.radius.min");
        let e = load(&["run.dt=\"small\""]).unwrap_err();
        assert!(e.to_string().contains("expected a number"), "{e}");
        assert!(!e.to_string().contains('\n'));
    }

    #[test]
    fn normal_cdf_matches_known_values() {
        assert!((normal_cdf(0.0) - 0.5).abs() < 1e-7);
        assert!((normal_cdf(1.96) - 0.975_002_1).abs() < 1e-6);
        assert!((normal_cdf(-1.0) - 0.158_655_25).abs() < 1e-6);
    }
}
