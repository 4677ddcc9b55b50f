//! TOML run description → validated [`Scene`].
//!
//! The file is parsed once into a `toml::Table`, `--set KEY=VALUE` overrides are applied by dotted
//! path (a table value, `--set 'particles={count=5}'`, replaces the whole table, and keys of the
//! file it would drop are refused by name). A walker over the table then refuses unknown keys,
//! values where tables belong and wrong types with its own messages; the accepted table, with the
//! schema's defaults filled in, is deserialised (serde) into raw sections, and one validation pass
//! range- and cross-checks their fields into the typed sections. The engine only ever sees a
//! [`Scene`]; every rejection is a [`ConfigError`] whose one-line message names where the value
//! came from (the file or `--set`), the key and the value. Units are CGS throughout.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::preflight::{
    densest_height, insertion_height, machine_memory, DtLimit, MemoryEstimate, DENSEST_PACKING,
    MAX_STEPS,
};
pub use super::sections::{
    BoxGeom, Drive, DtRule, OutputParams, Particles, RadiusDist, RunParams, Scene, Snapshots,
    Species, TheoryParams,
};

/// With `run.dt = "auto"`, the chosen step is at most this fraction of the stability limit
/// ([`DtLimit`]): a margin for the disks the limit's smallest pair does not cover (a lasting
/// contact of three, a disk pressed between the plate and another).
pub const AUTO_STABILITY_MARGIN: f64 = 0.5;
use crate::model::contact::CundallStrack;
use crate::model::law::ContactLaw;
use crate::model::laws::{Constants, Law};

/// Where a key's value came from, for error messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    /// The TOML file at this path.
    File(String),
    /// A `--set KEY=VALUE` override on the command line.
    Set,
    /// The built-in default.
    Default,
    /// The `config` attribute of a run file: a scene that has run. Read back with the same
    /// parsing and typing, but without the checks that depend on this machine or on today's
    /// policy (the memory estimate, the dt stability limit), so that a run made on a bigger node
    /// or by an older grainbox can still be analysed here.
    Stored(String),
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Origin::File(p) | Origin::Stored(p) => write!(f, "{p}"),
            Origin::Set => write!(f, "--set"),
            Origin::Default => write!(f, "default"),
        }
    }
}

/// A rejected configuration: one line, naming the origin, key and value.
///
/// Displayed as `ORIGIN: KEY = VALUE: REASON` (`ORIGIN: REASON` for whole-file errors). The
/// display is always a single line: control characters in any part (a `--set` key or a file name
/// may hold a newline) are escaped, and values longer than [`SHOWN_VALUE_CHARS`] are shortened
/// (the key is always shown whole).
#[derive(Debug, Clone, thiserror::Error)]
#[error("{}", self.line())]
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

/// Longest value (in characters) a [`ConfigError`] message repeats in full.
pub const SHOWN_VALUE_CHARS: usize = 120;

/// `s` with control characters escaped (`\n`, `\u{1b}`, ...), so it cannot break a line.
fn one_line(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// [`one_line`], shortened to [`SHOWN_VALUE_CHARS`] characters with the total length said.
fn shown(s: &str) -> String {
    let n = s.chars().count();
    if n <= SHOWN_VALUE_CHARS {
        return one_line(s);
    }
    let head: String = s.chars().take(SHOWN_VALUE_CHARS).collect();
    format!("{}... ({n} characters)", one_line(&head))
}

impl ConfigError {
    fn line(&self) -> String {
        let origin = one_line(&self.origin.to_string());
        if self.key.is_empty() {
            format!("{origin}: {}", one_line(&self.reason))
        } else {
            format!(
                "{origin}: {} = {}: {}",
                one_line(&self.key),
                shown(&self.value),
                one_line(&self.reason)
            )
        }
    }
}

/// The schema: every accepted key, its type and its default (`None` = required).
const SCHEMA: &[(&str, Kind, Option<&str>)] = &[
    ("particles.count", Kind::Int, None),
    ("particles.density", Kind::Float, None),
    ("particles.radius.mean", Kind::Float, None),
    ("particles.radius.std", Kind::Float, None),
    ("particles.radius.min", Kind::Float, None),
    ("particles.radius.max", Kind::Float, None),
    ("particles.initial", Kind::Str, Some("\"\"")),
    ("particles.species", Kind::Species, None),
    ("contact.law", Kind::Str, Some("\"cundall-strack\"")),
    ("contact.k_n", Kind::Float, None),
    ("contact.k_s", Kind::Float, None),
    ("contact.gamma_n", Kind::Float, None),
    ("contact.mu", Kind::Float, None),
    ("contact.shear_truncation", Kind::Bool, Some("true")),
    ("contact.onset_correction", Kind::Bool, Some("false")),
    ("contact.restitution", Kind::Float, None),
    ("contact.wall.k_n", Kind::Float, None),
    ("contact.wall.k_s", Kind::Float, None),
    ("contact.wall.gamma_n", Kind::Float, None),
    ("contact.wall.mu", Kind::Float, None),
    ("contact.wall.restitution", Kind::Float, None),
    ("box.width", Kind::Float, None),
    ("box.height", Kind::Float, None),
    ("box.gravity", Kind::Float, Some("981.0")),
    ("box.sidewalls", Kind::Bool, Some("false")),
    ("box.sidewalls_move", Kind::Bool, Some("false")),
    ("drive.amplitude", Kind::Float, None),
    ("drive.frequency", Kind::Float, None),
    ("drive.phase", Kind::Float, Some("0.0")),
    ("drive.waveform", Kind::Str, Some("\"sine\"")),
    ("drive.harmonics", Kind::Rows, None),
    ("drive.tap_every", Kind::Int, None),
    ("run.dt", Kind::FloatOrAuto, None),
    ("run.tolerance", Kind::Float, Some("1e-3")),
    ("run.seed", Kind::Int, Some("1")),
    ("run.relax_steps", Kind::Int, None),
    ("run.warmup_cycles", Kind::Int, None),
    ("run.measure_cycles", Kind::Int, None),
    ("run.samples_per_cycle", Kind::Int, Some("100")),
    ("run.skin", Kind::Float, Some("0.04")),
    ("run.integrator", Kind::Str, Some("\"gear5\"")),
    ("run.max_overlap", Kind::Float, Some("0.5")),
    ("run.checkpoint_every", Kind::Int, Some("0")),
    ("run.checkpoint_minutes", Kind::Float, Some("5.0")),
    ("output.path", Kind::Str, None),
    ("output.y_bins", Kind::Int, Some("40")),
    ("output.phase_bins", Kind::Int, Some("100")),
    ("output.x_bins", Kind::Int, Some("0")),
    ("output.y_max", Kind::Float, Some("0.0")),
    ("output.final_state", Kind::Str, Some("\"\"")),
    ("output.snapshot_every", Kind::Float, Some("0.0")),
    ("output.snapshot_from", Kind::Float, Some("0.0")),
    ("output.snapshot_cycles", Kind::Float, Some("0.0")),
    ("theory.t", Kind::Float, Some("1.0")),
    ("theory.q", Kind::Float, Some("1.0")),
    ("theory.r", Kind::Float, Some("1.0")),
    ("theory.gamma", Kind::Float, Some("-1.0")),
    ("theory.e_w", Kind::Float, Some("-1.0")),
    ("theory.a", Kind::Float, Some("1.0")),
];

/// Keys without a literal default that are not required either: the restitutions (instead of
/// the dampings) and the plates' constants, which default to the particles' values (the stored
/// config holds each one resolved); and the drive's keys that only one waveform takes (the sine's
/// and the taps' amplitude, the harmonics, the tap interval), required by that waveform.
const OPTIONAL: [&str; 10] = [
    "particles.species",
    "contact.restitution",
    "contact.wall.k_n",
    "contact.wall.k_s",
    "contact.wall.gamma_n",
    "contact.wall.mu",
    "contact.wall.restitution",
    "drive.amplitude",
    "drive.harmonics",
    "drive.tap_every",
];

/// `t` (a stored or effective config) as two configs of one run compare equal: every schema
/// default written in ([`with_schema_defaults`]), each plate constant a file written before
/// `[contact.wall]` lacks taken from the particles' (what such a run used), and the
/// restitutions left out (the stored config also holds the dampings they determine, and they
/// depend on the seed's mean disk).
pub fn comparable(t: &toml::Table) -> toml::Table {
    let mut table = with_schema_defaults(t);
    if let Some(toml::Value::Table(c)) = table.get_mut("contact") {
        c.remove("restitution");
        let particles: Vec<(String, toml::Value)> = ["k_n", "k_s", "gamma_n", "mu"]
            .iter()
            .filter_map(|k| c.get(*k).map(|v| (k.to_string(), v.clone())))
            .collect();
        let wall = c
            .entry("wall")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(w) = wall {
            w.remove("restitution");
            for (k, v) in particles {
                w.entry(k).or_insert(v);
            }
        }
    }
    table
}

/// `t` (a stored or effective config) with every schema default written in where the key is
/// absent: configs written before their defaults were stored compare equal to today's.
pub fn with_schema_defaults(t: &toml::Table) -> toml::Table {
    let mut table = t.clone();
    for (key, _, default) in SCHEMA {
        let Some(d) = default else { continue };
        let parts: Vec<&str> = key.split('.').collect();
        let Some((leaf, path)) = parts.split_last() else {
            continue;
        };
        if let Some(t) = table_at(&mut table, path) {
            t.entry(leaf.to_string())
                .or_insert_with(|| parse_set_value(d));
        }
    }
    table
}

/// Every dotted key the configuration accepts (the same keys `--set` takes), in schema order.
pub fn schema_keys() -> impl Iterator<Item = &'static str> {
    SCHEMA.iter().map(|(k, _, _)| *k)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Int,
    Float,
    /// A number or the string `"auto"` (`run.dt`).
    FloatOrAuto,
    Bool,
    Str,
    /// An array of `[n, amplitude, phase]` rows of numbers (`drive.harmonics`).
    Rows,
    /// An array of tables, each a species (`[[particles.species]]`: `name`, `count`,
    /// `density`, `radius` as a number or a `{mean, std, min, max}` table).
    Species,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Int => "an integer",
            Kind::Float => "a number",
            Kind::FloatOrAuto => "a number or \"auto\"",
            Kind::Bool => "true or false",
            Kind::Str => "a string",
            Kind::Rows => "an array of [n, amplitude, phase] rows",
            Kind::Species => "an array of [[particles.species]] tables",
        }
    }
}

/// A TOML table plus the origin of every leaf, so messages can say which source set a key.
struct Sourced {
    table: toml::Table,
    origins: BTreeMap<String, Origin>,
    /// The text's own origin (named for a key that nothing set, even in an empty file).
    file: Origin,
    /// Every `--set` whose value is a table, in order: such a value replaces the whole table.
    table_sets: Vec<TableSet>,
}

/// A `--set KEY={...}`: the table at KEY is replaced, not merged into.
struct TableSet {
    /// The dotted key set.
    key: String,
    /// The value as written on the command line.
    raw: String,
    /// The leaves below `key` that were there before (from the file or an earlier `--set`).
    replaced: Vec<String>,
    /// A leaf of the new value as a dotted `--set` (`particles.count=5`), for the hint.
    example: Option<String>,
}

impl TableSet {
    /// `; to change single keys give their dotted paths, e.g. --set particles.count=5`.
    fn hint(&self) -> String {
        match &self.example {
            Some(e) => format!("; to change single keys give their dotted paths, e.g. --set {e}"),
            None => String::new(),
        }
    }
}

/// Deepest key of the schema (`particles.radius.mean`): tables below this depth are reported as
/// values (and so refused by name) rather than walked, which bounds the recursion whatever the
/// nesting of the input.
const MAX_KEY_DEPTH: usize = 3;

/// Every leaf of a TOML table as (dotted key, value), depth first: `[a] b = 1` and `"a.b" = 1`
/// both give `("a.b", 1)`. Used for `--set` keys, sweep grids and config comparisons.
pub fn leaf_paths(prefix: &str, t: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
    leaf_paths_at(prefix, 1, t, out)
}

fn leaf_paths_at(
    prefix: &str,
    depth: usize,
    t: &toml::Table,
    out: &mut Vec<(String, toml::Value)>,
) {
    for (k, v) in t {
        let p = join(prefix, k);
        match v {
            toml::Value::Table(sub) if depth < MAX_KEY_DEPTH => {
                leaf_paths_at(&p, depth + 1, sub, out)
            }
            _ => out.push((p, v.clone())),
        }
    }
}

/// `prefix.k`, or `k` at the top level.
/// The shape of one `[[particles.species]]` table: its keys known and of the right type. `Err`
/// holds the offending leaf below the table (`.count`, `.radius.mean`, or `""` for the table
/// itself), its value and the reason.
fn species_shape(t: &toml::Value) -> Result<(), (String, &toml::Value, String)> {
    let number = |v: &toml::Value| v.is_float() || v.is_integer();
    let Some(table) = t.as_table() else {
        return Err((String::new(), t, "expected a table".into()));
    };
    for (k, v) in table {
        let ok = match k.as_str() {
            "name" => v.is_str(),
            "count" => v.is_integer(),
            "density" => number(v),
            "radius" => match v.as_table() {
                Some(r) => {
                    for (rk, rv) in r {
                        if !["mean", "std", "min", "max"].contains(&rk.as_str()) {
                            return Err((
                                format!(".radius.{rk}"),
                                rv,
                                "unknown key; known here: mean, std, min, max".into(),
                            ));
                        }
                        if !number(rv) {
                            return Err((format!(".radius.{rk}"), rv, "expected a number".into()));
                        }
                    }
                    true
                }
                None => number(v),
            },
            _ => {
                return Err((
                    format!(".{k}"),
                    v,
                    "unknown key; known here: name, count, density, radius".into(),
                ))
            }
        };
        if !ok {
            let what = match k.as_str() {
                "name" => "a string",
                "count" => "an integer",
                "radius" => "a number (cm) or a {mean, std, min, max} table",
                _ => "a number",
            };
            return Err((format!(".{k}"), v, format!("expected {what}")));
        }
    }
    Ok(())
}

fn join(prefix: &str, k: &str) -> String {
    if prefix.is_empty() {
        k.to_string()
    } else {
        format!("{prefix}.{k}")
    }
}

/// Number of parts of a dotted key.
fn depth_of(key: &str) -> usize {
    key.split('.').count()
}

/// The schema's kind and default of a leaf key, if it is one.
fn schema_leaf(key: &str) -> Option<(Kind, Option<&'static str>)> {
    SCHEMA
        .iter()
        .find(|(k, _, _)| *k == key)
        .map(|(_, kind, d)| (*kind, *d))
}

/// True when `key` names a table of the schema: a section (`box`) or a sub-table
/// (`particles.radius`); `""` is the top level.
fn is_schema_table(key: &str) -> bool {
    key.is_empty()
        || SCHEMA.iter().any(|(k, _, _)| {
            k.len() > key.len() && k.starts_with(key) && k[key.len()..].starts_with('.')
        })
}

/// The direct children of the schema table `table`, as full dotted keys in schema order (each
/// once), sub-tables marked: `particles.count, particles.density, particles.radius (a table)`.
fn schema_children(table: &str) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for (k, _, _) in SCHEMA {
        let rest = if table.is_empty() {
            Some(*k)
        } else {
            k.strip_prefix(table).and_then(|r| r.strip_prefix('.'))
        };
        let Some(rest) = rest else { continue };
        let child = join(table, rest.split('.').next().unwrap_or(rest));
        let shown = if is_schema_table(&child) {
            format!("{child} (a table)")
        } else if matches!(schema_leaf(&child), Some((Kind::Species, _))) {
            format!("{child} (tables)")
        } else {
            child
        };
        if !out.contains(&shown) {
            out.push(shown);
        }
    }
    out
}

/// Why the value of the schema table `table` is refused when it is not a table:
/// `expected a table (keys mean, std, min, max)`.
fn expected_table(table: &str) -> String {
    let names: Vec<String> = schema_children(table)
        .iter()
        .map(|c| {
            let c = c.strip_suffix(" (a table)").unwrap_or(c);
            let c = c.strip_suffix(" (tables)").unwrap_or(c);
            c.rsplit('.').next().unwrap_or(c).to_string()
        })
        .collect();
    format!("expected a table (keys {})", names.join(", "))
}

/// The sections of the schema, for messages: `particles, contact, box, ...`.
fn sections() -> String {
    schema_children("")
        .iter()
        .map(|c| c.strip_suffix(" (a table)").unwrap_or(c).to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Why the unknown `key` (below the schema table `table`; `inside` = the unknown sub-table it
/// lies in, if any) is refused, with the keys that are known there.
fn unknown_key(table: &str, inside: Option<&str>) -> String {
    if table.is_empty() {
        let name = inside.unwrap_or("");
        return format!(
            "unknown key: no section `{name}` (the sections are {})",
            sections()
        );
    }
    let known = schema_children(table).join(", ");
    match inside {
        Some(sub) => format!("unknown key: {table} has no table `{sub}`; known keys here: {known}"),
        None => format!("unknown key; known keys here: {known}"),
    }
}

/// Why the unknown dotted `key` is refused: [`unknown_key`] below the deepest schema table it
/// lies in.
fn unknown_reason(key: &str) -> String {
    let parts: Vec<&str> = key.split('.').collect();
    let mut table = String::new();
    let mut i = 0;
    while i + 1 < parts.len() && is_schema_table(&join(&table, parts[i])) {
        table = join(&table, parts[i]);
        i += 1;
    }
    let inside = (table.is_empty() || i + 1 < parts.len()).then_some(parts[i]);
    unknown_key(&table, inside)
}

/// Parse one `--set` value: TOML syntax first (numbers, booleans, quoted strings), a bare word
/// otherwise (so `--set output.path=out/x.h5` needs no quotes).
fn parse_set_value(raw: &str) -> toml::Value {
    let doc = format!("v = {raw}");
    match doc.parse::<toml::Table>() {
        // Exactly one value: `1\n[x]` or `1\nk = 2` is not one TOML value, so it is kept as
        // text (and then refused by type) instead of silently dropping the rest.
        Ok(t) if t.len() == 1 => t
            .get("v")
            .cloned()
            .unwrap_or(toml::Value::String(raw.into())),
        _ => toml::Value::String(raw.to_string()),
    }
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
        Ok(Sourced {
            table,
            origins,
            file: origin,
            table_sets: Vec::new(),
        })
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
        let value = parse_set_value(raw);
        self.set_path(key, value.clone(), raw)?;
        // Whatever was below `key` is gone: the new value's leaves come from this `--set`.
        let below = format!("{key}.");
        let replaced: Vec<String> = self
            .origins
            .keys()
            .filter(|k| k.starts_with(&below))
            .cloned()
            .collect();
        self.origins.retain(|k, _| !k.starts_with(&below));
        self.origins.insert(key.to_string(), Origin::Set);
        if let toml::Value::Table(t) = &value {
            let mut leaves = Vec::new();
            leaf_paths_at(key, depth_of(key) + 1, t, &mut leaves);
            let example = leaves
                .first()
                .map(|(k, v)| format!("{k}={}", show_value(v)));
            for (k, _) in leaves {
                self.origins.insert(k, Origin::Set);
            }
            self.table_sets.push(TableSet {
                key: key.to_string(),
                raw: raw.to_string(),
                replaced,
                example,
            });
        }
        Ok(())
    }

    /// Put `value` at the dotted `key`, creating the tables on the way.
    fn set_path(&mut self, key: &str, value: toml::Value, raw: &str) -> Result<(), ConfigError> {
        let parts: Vec<&str> = key.split('.').collect();
        let err = |reason: String| ConfigError {
            origin: Origin::Set,
            key: key.to_string(),
            value: raw.to_string(),
            reason,
        };
        if parts.iter().any(|p| p.is_empty()) {
            return Err(err(
                "malformed key (expected a dotted path such as contact.k_n)".into(),
            ));
        }
        // A value on the way: say whose mistake it is before touching anything.
        let mut prefix = String::new();
        let mut cur = &self.table;
        for p in &parts[..parts.len() - 1] {
            prefix = join(&prefix, p);
            match cur.get(*p) {
                None => break,
                Some(toml::Value::Table(t)) => cur = t,
                Some(v) => {
                    return Err(if is_schema_table(&prefix) {
                        // `box = 3` in the file, then `--set box.width=2`: the file is wrong.
                        ConfigError {
                            origin: self.origin(&prefix),
                            key: prefix.clone(),
                            value: show_value(v),
                            reason: expected_table(&prefix),
                        }
                    } else if let Some((kind, _)) = schema_leaf(&prefix) {
                        err(format!("{prefix} takes {}, not a table", kind.name()))
                    } else {
                        // Below a key the schema does not have: the `--set` key is unknown.
                        err(unknown_reason(key))
                    });
                }
            }
        }
        let mut cur = &mut self.table;
        for p in &parts[..parts.len() - 1] {
            let entry = cur
                .entry(p.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            cur = match entry {
                toml::Value::Table(t) => t,
                _ => unreachable!("checked above"),
            };
        }
        cur.insert(parts[parts.len() - 1].to_string(), value);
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

    /// The table with every defaulted key of [`SCHEMA`] that nothing set filled in (for
    /// deserialising; the effective TOML stays the text and the `--set`s). Call after the shape
    /// walker: every table on a key's path is then a table.
    fn with_defaults(&self) -> toml::Table {
        with_schema_defaults(&self.table)
    }

    /// Who set `key`: its own record, else that of the nearest table above it set as a whole (a
    /// `--set KEY={...}`), else the text itself (a value no leaf recorded, such as an empty
    /// inline table `k = {}`).
    fn origin(&self, key: &str) -> Origin {
        // A key inside an array of tables (`particles.species[2].count`) is the array's.
        let mut k = key.split('[').next().unwrap_or(key);
        loop {
            if let Some(o) = self.origins.get(k) {
                return o.clone();
            }
            match k.rsplit_once('.') {
                Some((head, _)) => k = head,
                None => return self.file.clone(),
            }
        }
    }

    /// The error for `table` (a table of the schema, `""` = the top level) or anything below it
    /// that has the wrong shape: an unknown key (named by its first leaf, with the keys known
    /// there), a value where a table belongs, a table (or any other wrong type) where a value
    /// belongs. Recurses only into tables of the schema, so never deeper than [`MAX_KEY_DEPTH`].
    fn check_shape(&self, table: &str, t: &toml::Table) -> Result<(), ConfigError> {
        for (k, v) in t {
            let key = join(table, k);
            let bad = |key: &str, v: &toml::Value, reason: String| ConfigError {
                origin: self.origin(key),
                key: key.to_string(),
                value: show_value(v),
                reason,
            };
            if is_schema_table(&key) {
                match v {
                    toml::Value::Table(sub) => self.check_shape(&key, sub)?,
                    _ => return Err(bad(&key, v, expected_table(&key))),
                }
            } else if let Some((kind, _)) = schema_leaf(&key) {
                let ok = match kind {
                    Kind::Int => v.is_integer(),
                    Kind::Float => v.is_float() || v.is_integer(),
                    Kind::FloatOrAuto => v.is_float() || v.is_integer() || v.is_str(),
                    Kind::Bool => v.is_bool(),
                    Kind::Str => v.is_str(),
                    Kind::Rows => v.as_array().is_some_and(|rows| {
                        rows.iter().all(|r| {
                            r.as_array().is_some_and(|r| {
                                r.len() == 3 && r.iter().all(|x| x.is_float() || x.is_integer())
                            })
                        })
                    }),
                    Kind::Species => match v.as_array() {
                        Some(tables) => {
                            for (i, t) in tables.iter().enumerate() {
                                if let Err((leaf, value, reason)) = species_shape(t) {
                                    let at = format!("{key}[{}]{leaf}", i + 1);
                                    return Err(bad(&at, value, reason));
                                }
                            }
                            true
                        }
                        None => false,
                    },
                };
                if !ok {
                    let not = if v.is_table() { ", not a table" } else { "" };
                    return Err(bad(&key, v, format!("expected {}{not}", kind.name())));
                }
            } else {
                // Named by its first leaf: `[x] y = 1` is refused as `x.y`.
                let mut depth = if table.is_empty() {
                    1
                } else {
                    depth_of(table) + 1
                };
                let (mut leaf, mut value) = (key, v);
                while let toml::Value::Table(sub) = value {
                    let Some((k, v)) = sub.iter().next().filter(|_| depth < MAX_KEY_DEPTH) else {
                        break;
                    };
                    leaf = join(&leaf, k);
                    value = v;
                    depth += 1;
                }
                return Err(bad(&leaf, value, unknown_reason(&leaf)));
            }
        }
        Ok(())
    }

    /// Refuse a `--set KEY={...}` that dropped keys the table had: a table value replaces the
    /// whole table, so the keys it does not repeat would be missing or silently take their
    /// defaults (a later `--set` of such a key puts it back).
    fn check_table_sets(&self) -> Result<(), ConfigError> {
        for ts in self.table_sets.iter().rev() {
            // Keys of the schema only: an unknown key the table value drops was never used.
            let mut lost: Vec<(usize, &str)> = ts
                .replaced
                .iter()
                .filter(|k| self.lookup(k).is_none())
                // A damping the table replaces by a restitution is not lost: it follows from it.
                .filter(|k| match k.as_str() {
                    "contact.gamma_n" => self.lookup("contact.restitution").is_none(),
                    "contact.wall.gamma_n" => self.lookup("contact.wall.restitution").is_none(),
                    _ => true,
                })
                .filter_map(|k| {
                    let at = SCHEMA.iter().position(|(s, _, _)| s == k)?;
                    Some((at, k.as_str()))
                })
                .collect();
            lost.sort_unstable();
            let lost: Vec<&str> = lost.into_iter().map(|(_, k)| k).collect();
            if lost.is_empty() {
                continue;
            }
            let required: Vec<&str> = lost
                .iter()
                .copied()
                .filter(|k| self.required_here(k))
                .collect();
            let what = if required.is_empty() {
                format!(
                    "replaces the whole table and drops {} (they would silently take their defaults)",
                    lost.join(", ")
                )
            } else {
                format!(
                    "replaces the whole table and leaves {} missing",
                    required.join(", ")
                )
            };
            return Err(ConfigError {
                origin: Origin::Set,
                key: ts.key.clone(),
                value: ts.raw.clone(),
                reason: format!("{what}{}", ts.hint()),
            });
        }
        Ok(())
    }

    /// Whether `key` must be given in this table: a key of the schema without a default and not
    /// optional; the sine's and the taps' amplitude unless the waveform is the harmonics.
    fn required_here(&self, key: &str) -> bool {
        match key {
            "drive.amplitude" => {
                self.lookup("drive.waveform").and_then(|v| v.as_str()) != Some("harmonics")
            }
            _ => matches!(schema_leaf(key), Some((_, None))) && !OPTIONAL.contains(&key),
        }
    }

    /// The error for the required `key` that nothing gave: the file's fault, or that of a
    /// `--set` whose table value (replacing or creating the table above `key`) lacks it.
    fn missing(&self, key: &str) -> ConfigError {
        let by_set = self.table_sets.iter().rev().find(|ts| {
            key.len() > ts.key.len()
                && key.starts_with(&ts.key)
                && key[ts.key.len()..].starts_with('.')
        });
        match by_set {
            Some(ts) => ConfigError {
                origin: Origin::Set,
                key: ts.key.clone(),
                value: ts.raw.clone(),
                reason: format!(
                    "a table value leaves the required key {key} missing{}",
                    ts.hint()
                ),
            },
            None => ConfigError {
                origin: self.file.clone(),
                key: key.into(),
                value: "<missing>".into(),
                reason: "required key is missing".into(),
            },
        }
    }
}

/// The table at the dotted `path` below `t`, created where absent; `None` if a value is in the
/// way.
fn table_at<'t>(t: &'t mut toml::Table, path: &[&str]) -> Option<&'t mut toml::Table> {
    match path.split_first() {
        None => Some(t),
        Some((p, rest)) => match t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
        {
            toml::Value::Table(sub) => table_at(sub, rest),
            _ => None,
        },
    }
}

/// A value as a message shows it: finite floats in Rust's shortest form (`1e-300`, not the 300
/// digits TOML's writer spells out), everything else in TOML syntax.
fn show_value(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(x) if x.is_finite() => format!("{x:?}"),
        _ => v.to_string(),
    }
}

/// The sections as deserialised from the checked table, before the validation pass. Every field
/// is an `Option`: `None` is a required key nothing gave (the defaults of [`SCHEMA`] are filled
/// in before deserialising). The types are the schema's kinds (integers as `i64`, TOML's own
/// integer, so a negative count reaches the range check; a TOML integer is accepted for a
/// number); the shape walker has already refused every unknown key and wrong type with its own
/// message, so `deny_unknown_fields` only guards the structs and the schema against drifting apart.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    #[serde(default)]
    particles: RawParticles,
    #[serde(default)]
    contact: RawContact,
    #[serde(default, rename = "box")]
    geometry: RawBox,
    #[serde(default)]
    drive: RawDrive,
    #[serde(default)]
    run: RawRun,
    #[serde(default)]
    output: RawOutput,
    #[serde(default)]
    theory: RawTheory,
}

/// `[particles]` as given.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawParticles {
    count: Option<i64>,
    density: Option<f64>,
    #[serde(default)]
    radius: RawRadius,
    initial: Option<String>,
    species: Option<Vec<RawSpecies>>,
}

/// One `[[particles.species]]` table as given.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpecies {
    name: Option<String>,
    count: Option<i64>,
    density: Option<f64>,
    radius: Option<RawSpeciesRadius>,
}

/// A species' `radius`: one radius (cm), or a distribution like `[particles.radius]`.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum RawSpeciesRadius {
    One(f64),
    Dist(RawRadius),
}

/// `[particles.radius]` as given.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRadius {
    mean: Option<f64>,
    std: Option<f64>,
    min: Option<f64>,
    max: Option<f64>,
}

/// `[contact]` as given.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawContact {
    law: Option<String>,
    k_n: Option<f64>,
    k_s: Option<f64>,
    gamma_n: Option<f64>,
    mu: Option<f64>,
    shear_truncation: Option<bool>,
    onset_correction: Option<bool>,
    restitution: Option<f64>,
    #[serde(default)]
    wall: RawWall,
}

/// `[contact.wall]` as given.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWall {
    k_n: Option<f64>,
    k_s: Option<f64>,
    gamma_n: Option<f64>,
    mu: Option<f64>,
    restitution: Option<f64>,
}

/// `[box]` as given.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBox {
    width: Option<f64>,
    height: Option<f64>,
    gravity: Option<f64>,
    sidewalls: Option<bool>,
    sidewalls_move: Option<bool>,
}

/// `[drive]` as given.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDrive {
    amplitude: Option<f64>,
    frequency: Option<f64>,
    phase: Option<f64>,
    waveform: Option<String>,
    harmonics: Option<Vec<Vec<f64>>>,
    tap_every: Option<i64>,
}

/// `[run]` as given.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRun {
    dt: Option<RawDt>,
    tolerance: Option<f64>,
    seed: Option<i64>,
    relax_steps: Option<i64>,
    warmup_cycles: Option<i64>,
    measure_cycles: Option<i64>,
    samples_per_cycle: Option<i64>,
    skin: Option<f64>,
    integrator: Option<String>,
    max_overlap: Option<f64>,
    checkpoint_every: Option<i64>,
    checkpoint_minutes: Option<f64>,
}

/// `run.dt` as given: seconds, or a word (only `"auto"` is accepted).
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum RawDt {
    Seconds(f64),
    Word(String),
}

/// `[output]` as given.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOutput {
    path: Option<String>,
    y_bins: Option<i64>,
    phase_bins: Option<i64>,
    x_bins: Option<i64>,
    y_max: Option<f64>,
    final_state: Option<String>,
    snapshot_every: Option<f64>,
    snapshot_from: Option<f64>,
    snapshot_cycles: Option<f64>,
}

/// `[theory]` as given.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTheory {
    t: Option<f64>,
    q: Option<f64>,
    r: Option<f64>,
    gamma: Option<f64>,
    e_w: Option<f64>,
    a: Option<f64>,
}

impl RawScene {
    /// Deserialise the table the walker accepted, with the defaults filled in. Cannot fail after
    /// the walker; if it ever does, the error is a [`ConfigError`] naming the key serde stopped
    /// at (`toml` says it on a line `in `KEY``), never a panic.
    fn of(src: &Sourced) -> Result<RawScene, ConfigError> {
        src.with_defaults()
            .try_into()
            .map_err(|e: toml::de::Error| {
                let shown = e.to_string();
                let key = shown
                    .lines()
                    .find_map(|l| l.strip_prefix("in `")?.strip_suffix('`'))
                    .unwrap_or("")
                    .to_string();
                let value = src.lookup(&key).map_or_else(|| "<file>".into(), show_value);
                ConfigError {
                    origin: src.origin(&key),
                    value,
                    reason: format!("does not fit the schema: {}", one_line(e.message())),
                    key,
                }
            })
    }
}

/// The validation pass's checks of one value read from a [`RawScene`]: each names the key, and
/// its message the value as written and who set it.
/// The constants' record of the linear law (the scene's `contact` and `wall`): the values as
/// given, whatever law runs.
fn record(c: &Constants) -> CundallStrack {
    use crate::model::laws::FromConstants;
    // The linear law takes any constants as they are.
    CundallStrack::from_constants(c).unwrap_or_else(|_| unreachable!("the linear law refuses none"))
}

/// Radii drawn for the mean disk of a restitution: the seed's first this many (all of them in
/// any bed up to a million disks; beyond, their mean mass is within ~10⁻⁴ of the whole bed's).
const MEAN_DISK_DRAWS: usize = 1_000_000;

/// The scene's law by name and the mean disk its restitutions refer to: two mean disks
/// (m_e = m/2, R_e = a/2) for the particles, a mean disk on a plate (m_e = m, R_e = a) for the
/// walls, at the scene's impact speed (the Hertzian restitution depends on it).
struct Laws<'a> {
    name: &'a str,
    /// Areal density, g/cm².
    density: f64,
    /// Impact speed, cm/s.
    impact: f64,
    /// Mean disk mass, g, once drawn.
    mean_mass: std::cell::OnceCell<f64>,
    /// Draws it (or refuses the radius interval).
    draw_mean_mass: &'a dyn Fn() -> Result<f64, ConfigError>,
}

impl Laws<'_> {
    /// The law with constants `k`, or the refusal of the key the law names.
    fn build(&self, c: &Check, k: &Constants) -> Result<Law, ConfigError> {
        match Law::named(self.name, k) {
            Ok(Some(law)) => Ok(law),
            Ok(None) => Err(c.bad("contact.law", "not a registered law")),
            Err((key, reason)) => Err(c.bad(key, reason)),
        }
    }

    /// (m_e, R_e) of the mean collision: two mean disks, or one on a plate.
    fn mean_pair(&self, wall: bool) -> Result<(f64, f64), ConfigError> {
        let m = match self.mean_mass.get() {
            Some(m) => *m,
            None => {
                let m = (self.draw_mean_mass)()?;
                *self.mean_mass.get_or_init(|| m)
            }
        };
        let a = (m / (self.density * std::f64::consts::PI)).sqrt();
        Ok(if wall { (m, a) } else { (0.5 * m, 0.5 * a) })
    }

    /// Normal restitution of the mean collision under `law`.
    fn restitution(&self, law: &Law, wall: bool) -> Result<f64, ConfigError> {
        let (m_e, r_e) = self.mean_pair(wall)?;
        Ok(law.impact(m_e, r_e, self.impact).restitution)
    }

    /// The damping γ_n: as given (`gamma`), or the one whose mean collision has the given
    /// restitution (`e`), found by bisection (e falls monotonically with γ_n under both laws).
    /// Both given: a `--set` of one replaces the file's other (the stored config holds both);
    /// from the same source they must agree, and the given γ_n is kept.
    fn damping(
        &self,
        c: &Check,
        k: &Constants,
        (gkey, gamma): (&str, Option<f64>),
        (ekey, e): (&str, Option<f64>),
        wall: bool,
    ) -> Result<f64, ConfigError> {
        let set = |key: &str| c.src.origin(key) == Origin::Set;
        let (gamma, e) = match (gamma, e) {
            (Some(g), Some(_)) if set(gkey) && !set(ekey) => (Some(g), None),
            (Some(_), Some(e)) if set(ekey) && !set(gkey) => (None, Some(e)),
            other => other,
        };
        let Some(e) = e else {
            return c.non_negative(gkey, gamma);
        };
        let e = c.number(ekey, Some(e))?;
        if !(0.0..=1.0).contains(&e) {
            return Err(c.bad(ekey, "a restitution: must be in [0, 1]"));
        }
        let at = |g: f64| -> Result<f64, ConfigError> {
            self.restitution(&self.build(c, &Constants { gamma_n: g, ..*k })?, wall)
        };
        if let Some(g) = gamma {
            let g = c.non_negative(gkey, Some(g))?;
            // A stored config records the damping that ran: it wins.
            if matches!(c.src.origin(gkey), Origin::Stored(_)) {
                return Ok(g);
            }
            // Both from one file or both set: compared in e, where a damping near 0 (e near 1)
            // is well conditioned.
            let eg = at(g)?;
            if (eg - e).abs() <= 1e-9 {
                return Ok(g);
            }
            return Err(c.bad(
                gkey,
                format!(
                    "disagrees with {ekey} = {e} (it gives e = {eg:.6} here): give one of them"
                ),
            ));
        }
        if e == 1.0 {
            return Ok(0.0);
        }
        if e == 0.0 {
            // Overdamped: every γ_n beyond the critical one gives e = 0.
            return Err(c.bad(
                ekey,
                format!("0 (overdamped) does not determine {gkey}: give {gkey}"),
            ));
        }
        let (mut lo, mut hi) = (0.0, 1.0);
        let mut doublings = 0;
        while at(hi)? > e {
            (lo, hi) = (hi, 2.0 * hi);
            doublings += 1;
            if doublings > 200 {
                return Err(c.bad(ekey, "no damping reaches this restitution"));
            }
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            if at(mid)? > e {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let g = 0.5 * (lo + hi);
        // The reference collision resolves e only so finely (e at γ_n = 0 is 1 − O(1e-8) for the
        // Hertzian one): a restitution it cannot reach is refused, not approximated.
        let got = at(g)?;
        if (got - e).abs() > 1e-9 {
            return Err(c.bad(
                ekey,
                format!("no {gkey} gives it here (the nearest gives e = {got:.9})"),
            ));
        }
        Ok(g)
    }
}

/// `[drive]` validated: the waveform and the keys it takes, each refused where another
/// waveform's (docs/physics.md §19).
fn drive(c: &Check, d: RawDrive) -> Result<Drive, ConfigError> {
    use crate::model::drive::{Harmonic, Waveform, MAX_HARMONICS};
    let frequency = c.positive("drive.frequency", d.frequency)?;
    let phase = c.number("drive.phase", d.phase)?;
    let name = c.string("drive.waveform", d.waveform)?;
    let only = |key: &str, given: bool, waveform: &str| {
        if given {
            Err(c.bad(
                key,
                format!("is only read with drive.waveform = \"{waveform}\""),
            ))
        } else {
            Ok(())
        }
    };
    let waveform = match name.as_str() {
        "sine" | "taps" => {
            only("drive.harmonics", d.harmonics.is_some(), "harmonics")?;
            let amplitude = c.non_negative("drive.amplitude", d.amplitude)?;
            if name == "sine" {
                only("drive.tap_every", d.tap_every.is_some(), "taps")?;
                Waveform::Sine { amplitude, phase }
            } else {
                if phase != 0.0 {
                    return Err(c.bad(
                        "drive.phase",
                        "taps start from the plate at rest (y_b = 0): no phase",
                    ));
                }
                let every = c.int("drive.tap_every", d.tap_every, 1, u32::MAX as u64)?;
                Waveform::Taps { amplitude, every }
            }
        }
        "harmonics" => {
            if d.amplitude.is_some() {
                return Err(c.bad(
                    "drive.amplitude",
                    "the harmonics give the amplitudes (drive.harmonics = [[n, amplitude, phase], ...])",
                ));
            }
            only("drive.tap_every", d.tap_every.is_some(), "taps")?;
            let rows = d
                .harmonics
                .ok_or_else(|| c.src.missing("drive.harmonics"))?;
            if rows.is_empty() || rows.len() > MAX_HARMONICS {
                return Err(c.bad(
                    "drive.harmonics",
                    format!("needs 1 to {MAX_HARMONICS} rows [n, amplitude, phase]"),
                ));
            }
            let mut terms = Vec::with_capacity(rows.len());
            for (i, r) in rows.iter().enumerate() {
                let row = i + 1;
                let (n, amplitude, p) = (r[0], r[1], r[2]);
                if !((1.0..=1000.0).contains(&n) && n.fract() == 0.0) {
                    return Err(c.bad(
                        "drive.harmonics",
                        format!("row {row}: n = {n} must be an integer multiple of drive.frequency in [1, 1000]"),
                    ));
                }
                if !(amplitude.is_finite() && amplitude >= 0.0 && p.is_finite()) {
                    return Err(c.bad(
                        "drive.harmonics",
                        format!("row {row}: the amplitude (cm) must be a finite number >= 0 and the phase (rad) finite"),
                    ));
                }
                if terms.iter().any(|h: &Harmonic| h.n == n as u32) {
                    return Err(c.bad(
                        "drive.harmonics",
                        format!("row {row}: harmonic n = {n} is given twice"),
                    ));
                }
                terms.push(Harmonic {
                    n: n as u32,
                    amplitude,
                    phase: p,
                });
            }
            Waveform::harmonics(&terms, phase).expect("1..=MAX_HARMONICS rows")
        }
        _ => {
            return Err(c.bad(
                "drive.waveform",
                "expected \"sine\", \"harmonics\" or \"taps\"",
            ))
        }
    };
    Ok(Drive {
        amplitude: waveform.peaks().reach,
        frequency,
        waveform,
    })
}

struct Check<'a> {
    src: &'a Sourced,
}

impl Check<'_> {
    /// The refusal of `key`: its value as written (or its default) and its origin.
    fn bad(&self, key: &str, reason: impl Into<String>) -> ConfigError {
        let (value, origin) = match self.src.lookup(key) {
            Some(v) => (show_value(v), self.src.origin(key)),
            None => match schema_leaf(key).and_then(|(_, d)| d) {
                Some(d) => (show_value(&parse_set_value(d)), Origin::Default),
                None => ("<missing>".into(), self.src.file.clone()),
            },
        };
        ConfigError {
            origin,
            key: key.into(),
            value,
            reason: reason.into(),
        }
    }

    /// The value, or the error for a required key nothing gave.
    fn given<T>(&self, key: &str, v: Option<T>) -> Result<T, ConfigError> {
        v.ok_or_else(|| self.src.missing(key))
    }

    fn number(&self, key: &str, v: Option<f64>) -> Result<f64, ConfigError> {
        let x = self.given(key, v)?;
        if !x.is_finite() {
            return Err(self.bad(key, "must be a finite number"));
        }
        Ok(x)
    }

    fn positive(&self, key: &str, v: Option<f64>) -> Result<f64, ConfigError> {
        let x = self.number(key, v)?;
        if x <= 0.0 {
            return Err(self.bad(key, "must be > 0"));
        }
        Ok(x)
    }

    fn non_negative(&self, key: &str, v: Option<f64>) -> Result<f64, ConfigError> {
        let x = self.number(key, v)?;
        if x < 0.0 {
            return Err(self.bad(key, "must be >= 0"));
        }
        Ok(x)
    }

    fn int(&self, key: &str, v: Option<i64>, min: u64, max: u64) -> Result<u64, ConfigError> {
        let i = self.given(key, v)?;
        if i < 0 || (i as u64) < min || (i as u64) > max {
            return Err(self.bad(key, format!("must be an integer in [{min}, {max}]")));
        }
        Ok(i as u64)
    }

    fn string(&self, key: &str, v: Option<String>) -> Result<String, ConfigError> {
        match self.given(key, v)? {
            s if !s.is_empty() => Ok(s),
            _ => Err(self.bad(key, "expected a non-empty string")),
        }
    }
}

/// Largest particle count the layout can index: particle numbers are `u32` in the neighbour
/// tables. Below it the memory estimate ([`MemoryEstimate`]) decides what the machine can hold.
pub const MAX_PARTICLES: u64 = u32::MAX as u64 - 1;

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

    /// The scene's typical impact speed, cm/s ([`crate::scene::preflight::impact_speed`]): where
    /// `check` evaluates a law whose collisions depend on the speed.
    pub fn impact_speed(&self) -> f64 {
        crate::scene::preflight::impact_speed(
            self.drive.peak_velocity(),
            self.geometry.gravity,
            self.particles.radius.mean,
        )
    }

    /// The largest stable step of the scene's law and integrator
    /// ([`crate::scene::preflight::DtLimit`]).
    pub fn dt_limit(&self) -> DtLimit {
        DtLimit::for_particles(
            &self.particles,
            &self.law,
            &self.wall_law,
            self.run.integrator,
            self.impact_speed(),
        )
    }

    /// Validate TOML text (with `--set` overrides) into a scene. `origin` names the text in errors.
    /// A `particles.initial` file is read from the path as given (relative: to the current
    /// directory).
    pub fn from_toml(text: &str, origin: Origin, sets: &[String]) -> Result<Scene, ConfigError> {
        Scene::from_toml_with(text, origin, sets, None)
    }

    /// A scene stored in a run file: its TOML text, and the initial state's CSV text stored beside
    /// it (read instead of the file `particles.initial` named, which may have moved since).
    pub fn from_stored(
        text: &str,
        origin: Origin,
        initial_csv: Option<&str>,
    ) -> Result<Scene, ConfigError> {
        Scene::from_toml_with(text, origin, &[], initial_csv)
    }

    /// [`Scene::from_stored`] with `--set KEY=VALUE` overrides applied (what `analyze --set
    /// theory.*` asks of a stored run); the caller decides which keys may change.
    pub fn from_stored_with(
        text: &str,
        origin: Origin,
        initial_csv: Option<&str>,
        sets: &[String],
    ) -> Result<Scene, ConfigError> {
        Scene::from_toml_with(text, origin, sets, initial_csv)
    }

    fn from_toml_with(
        text: &str,
        origin: Origin,
        sets: &[String],
        initial_csv: Option<&str>,
    ) -> Result<Scene, ConfigError> {
        let ran = matches!(origin, Origin::Stored(_));
        let mut src = Sourced::from_text(text, origin)?;
        for kv in sets {
            src.apply_set(kv)?;
        }
        // Unknown keys and wrong table shapes first: a typo must never be silently ignored.
        src.check_shape("", &src.table)?;
        // Then what a `--set KEY={...}` dropped from the table it replaced.
        src.check_table_sets()?;

        // The accepted table, deserialised into the raw sections; then the one validation pass.
        let raw = RawScene::of(&src)?;
        let c = Check { src: &src };
        let p = raw.particles;
        let initial_path = p.initial.clone().unwrap_or_default();
        let mut species = Vec::new();
        let (count, density, radius, initial) = if let Some(raw) = p.species {
            if !initial_path.is_empty() {
                return Err(c.bad(
                    "particles.species",
                    "not used with particles.initial (its file gives the disks): remove one",
                ));
            }
            species = read_species(&c, raw)?;
            let (density, radius) = pooled(&species);
            (species.iter().map(|s| s.count).sum(), density, radius, None)
        } else if initial_path.is_empty() {
            let rd = p.radius;
            let count = c.int("particles.count", p.count, 1, MAX_PARTICLES)? as usize;
            let density = c.positive("particles.density", p.density)?;
            let mean = c.positive("particles.radius.mean", rd.mean)?;
            let std = c.non_negative("particles.radius.std", rd.std)?;
            let min = c.positive("particles.radius.min", rd.min)?;
            let max = c.positive("particles.radius.max", rd.max)?;
            if min > max {
                return Err(c.bad(
                    "particles.radius.min",
                    format!("must not exceed particles.radius.max = {max}"),
                ));
            }
            let radius = RadiusDist {
                mean,
                std,
                min,
                max,
            };
            (count, density, radius, None)
        } else {
            let state = read_initial(&c, &initial_path, initial_csv)?;
            let density = c.positive("particles.density", p.density)?;
            let radius = state_radii(&state);
            (
                state.len(),
                density,
                radius,
                Some(std::sync::Arc::new(state)),
            )
        };
        // The disks as validated; `initial` and `species` are the checks' views of them.
        let parts = Particles {
            count,
            density,
            radius,
            species: std::mem::take(&mut species),
            initial,
        };
        let (initial, species) = (&parts.initial, &parts.species);
        let max = radius.max;
        let k = raw.contact;
        let law_name = c.string("contact.law", k.law)?;
        if !Law::NAMES.contains(&law_name.as_str()) {
            let names: Vec<String> = Law::NAMES.iter().map(|n| format!("\"{n}\"")).collect();
            return Err(c.bad("contact.law", format!("expected {}", names.join(" or "))));
        }
        let b = raw.geometry;
        let geometry = BoxGeom {
            width: c.positive("box.width", b.width)?,
            height: c.positive("box.height", b.height)?,
            gravity: c.non_negative("box.gravity", b.gravity)?,
            sidewalls: match (c.given("box.sidewalls", b.sidewalls)?, b.sidewalls_move) {
                (false, Some(true)) => {
                    return Err(c.bad("box.sidewalls_move", "needs box.sidewalls = true"))
                }
                (false, _) => crate::model::wall::Sidewalls::None,
                (true, Some(true)) => crate::model::wall::Sidewalls::Moving,
                (true, _) => crate::model::wall::Sidewalls::Fixed,
            },
        };
        let drive = drive(&c, raw.drive)?;
        let impact = crate::scene::preflight::impact_speed(
            drive.peak_velocity(),
            geometry.gravity,
            radius.mean,
        );
        // The mean disk the restitutions are given for: the mean mass of the radii the seed
        // draws (or the initial state's), as `grainbox check` reports its collisions; drawn
        // only when needed, after the interval is known to hold mass.
        let seed = c.int("run.seed", raw.run.seed, 0, i64::MAX as u64)?;
        let draw_mean_mass = || -> Result<f64, ConfigError> {
            Ok(match initial {
                Some(state) => {
                    let n = state.len().max(1) as f64;
                    density * std::f64::consts::PI * state.radius.iter().map(|a| a * a).sum::<f64>()
                        / n
                }
                None if count <= MEAN_DISK_DRAWS && !species.is_empty() => {
                    // The disks the run draws, each of its species' density.
                    let (radii, rho) =
                        parts.draw(&mut crate::model::rng::Rng::new(seed), MEAN_DISK_DRAWS);
                    let pi = std::f64::consts::PI;
                    let sum: f64 = radii.iter().zip(&rho).map(|(a, r)| r * pi * a * a).sum();
                    sum / radii.len().max(1) as f64
                }
                None if !species.is_empty() => {
                    // A bed beyond a million disks: each species' mean mass from a share of
                    // the draws in proportion to its count, weighted by the count.
                    let n = count as f64;
                    species
                        .iter()
                        .map(|s| {
                            let share = ((s.count as f64 / n) * MEAN_DISK_DRAWS as f64).ceil();
                            let r = &s.radius;
                            let m = crate::model::rng::mean_disk_mass(
                                seed,
                                (r.mean, r.std, r.min, r.max),
                                (share as usize).clamp(1, s.count),
                                s.density,
                            );
                            s.count as f64 / n * m
                        })
                        .sum()
                }
                None => {
                    radius
                        .check_mass(count)
                        .map_err(|reason| c.bad("particles.radius.mean", reason))?;
                    crate::model::rng::mean_disk_mass(
                        seed,
                        (radius.mean, radius.std, radius.min, radius.max),
                        count.min(MEAN_DISK_DRAWS),
                        density,
                    )
                }
            })
        };
        let laws = Laws {
            name: &law_name,
            density,
            impact,
            mean_mass: std::cell::OnceCell::new(),
            draw_mean_mass: &draw_mean_mass,
        };
        let shear_truncation = c.given("contact.shear_truncation", k.shear_truncation)?;
        let onset_correction = c.given("contact.onset_correction", k.onset_correction)?;
        let k_n = c.positive("contact.k_n", k.k_n)?;
        let k_s = c.non_negative("contact.k_s", k.k_s)?;
        let mu = c.non_negative("contact.mu", k.mu)?;
        let particles_set = Constants {
            k_n,
            k_s,
            gamma_n: 0.0,
            mu,
            shear_truncation,
            onset_correction,
        };
        let gamma_n = laws.damping(
            &c,
            &particles_set,
            ("contact.gamma_n", k.gamma_n),
            ("contact.restitution", k.restitution),
            false,
        )?;
        let contact = record(&Constants {
            gamma_n,
            ..particles_set
        });
        let law = laws.build(
            &c,
            &Constants {
                gamma_n,
                ..particles_set
            },
        )?;
        let w = k.wall;
        let wall_set = Constants {
            k_n: match w.k_n {
                None => k_n,
                v => c.positive("contact.wall.k_n", v)?,
            },
            k_s: match w.k_s {
                None => k_s,
                v => c.non_negative("contact.wall.k_s", v)?,
            },
            gamma_n: 0.0,
            mu: match w.mu {
                None => mu,
                v => c.non_negative("contact.wall.mu", v)?,
            },
            shear_truncation,
            onset_correction,
        };
        // The plates' damping: given, from their restitution, or (neither given) the
        // particles' own γ_n (1/s: the same dashpot constant, whatever the other wall keys).
        let wall_gamma = if w.gamma_n.is_none() && w.restitution.is_none() {
            gamma_n
        } else {
            laws.damping(
                &c,
                &wall_set,
                ("contact.wall.gamma_n", w.gamma_n),
                ("contact.wall.restitution", w.restitution),
                true,
            )?
        };
        let wall_set = Constants {
            gamma_n: wall_gamma,
            ..wall_set
        };
        let wall = record(&wall_set);
        let wall_law = laws.build(&c, &wall_set)?;
        let u = raw.run;
        let tolerance = c.positive("run.tolerance", u.tolerance)?;
        if tolerance >= 0.5 {
            return Err(c.bad("run.tolerance", "a relative error: must be < 0.5"));
        }
        let (dt, dt_rule) = match u.dt {
            Some(RawDt::Seconds(x)) => (c.positive("run.dt", Some(x))?, DtRule::Given),
            // A stable placeholder, replaced when the step is chosen (`Scene::with_chosen_dt`).
            Some(RawDt::Word(w)) if w == "auto" => (f64::NAN, DtRule::Auto),
            Some(RawDt::Word(_)) => {
                return Err(c.bad("run.dt", "expected a number (s) or \"auto\""))
            }
            None => (c.positive("run.dt", None)?, DtRule::Given),
        };
        let mut run = RunParams {
            dt,
            dt_rule,
            tolerance,
            seed,
            relax_steps: c.int("run.relax_steps", u.relax_steps, 0, 1 << 40)?,
            warmup_cycles: c.int("run.warmup_cycles", u.warmup_cycles, 0, 1 << 30)?,
            measure_cycles: c.int("run.measure_cycles", u.measure_cycles, 1, 1 << 30)?,
            samples_per_cycle: c.int("run.samples_per_cycle", u.samples_per_cycle, 1, 1 << 20)?,
            skin: c.positive("run.skin", u.skin)?,
            integrator: match c.string("run.integrator", u.integrator)?.as_str() {
                "gear5" => crate::model::integrate::Integrator::Gear5,
                "verlet" => crate::model::integrate::Integrator::VelocityVerlet,
                _ => return Err(c.bad("run.integrator", "expected \"gear5\" or \"verlet\"")),
            },
            max_overlap: c.positive("run.max_overlap", u.max_overlap)?,
            checkpoint_every: c.int("run.checkpoint_every", u.checkpoint_every, 0, 1 << 30)?,
            checkpoint_minutes: c.positive("run.checkpoint_minutes", u.checkpoint_minutes)?,
        };
        if run.dt_rule == DtRule::Auto && !matches!(law, Law::CundallStrack(_)) {
            return Err(c.bad(
                "run.dt",
                format!(
                    "\"auto\" chooses the step of the cundall-strack law only; give run.dt in s \
                     for contact.law = \"{}\" (grainbox check prints its contact time)",
                    law.name()
                ),
            ));
        }
        if run.dt_rule == DtRule::Auto {
            // Until the step is chosen (study::timestep), the checks below see the most it can
            // be: the chosen step never exceeds half the stability limit.
            let limit = DtLimit::for_particles(&parts, &law, &wall_law, run.integrator, impact);
            if limit.dt_max.is_nan() {
                return Err(c.bad("run.dt", limit.refusal(f64::NAN)));
            }
            run.dt = AUTO_STABILITY_MARGIN * limit.dt_max;
        }
        let o = raw.output;
        let y_max = c.non_negative("output.y_max", o.y_max)?;
        let output = OutputParams {
            path: PathBuf::from(c.string("output.path", o.path)?),
            y_bins: c.int("output.y_bins", o.y_bins, 0, 1 << 16)? as usize,
            phase_bins: c.int("output.phase_bins", o.phase_bins, 1, 1 << 16)? as usize,
            x_bins: c.int("output.x_bins", o.x_bins, 0, 1 << 12)? as usize,
            y_max: (y_max > 0.0).then_some(y_max),
            final_state: o.final_state.filter(|f| !f.is_empty()).map(PathBuf::from),
            snapshots: Snapshots {
                every: c.non_negative("output.snapshot_every", o.snapshot_every)?,
                from: c.non_negative("output.snapshot_from", o.snapshot_from)?,
                cycles: c.non_negative("output.snapshot_cycles", o.snapshot_cycles)?,
            },
        };
        if geometry.sidewalls.on() && run.max_overlap >= 1.0 {
            return Err(c.bad(
                "run.max_overlap",
                "must be < 1 with box.sidewalls: a disk overlapping a wall by its radius has \
                 crossed it",
            ));
        }
        if output.x_bins > 0 && output.y_bins == 0 {
            return Err(c.bad(
                "output.x_bins",
                "the flow field's rows are the height bins: needs output.y_bins > 0",
            ));
        }
        let cycles_run = (run.warmup_cycles + run.measure_cycles) as f64;
        if output.snapshots.every > 0.0 {
            // A frame per step is the finest cadence; a schedule of more frames than that is a
            // mistake in units, not a wish.
            let steps_per_cycle = 1.0 / (drive.frequency * run.dt);
            if output.snapshots.every * steps_per_cycle < 1.0 {
                return Err(c.bad(
                    "output.snapshot_every",
                    format!(
                        "{} cycles is less than one step ({:.3e} cycles at run.dt)",
                        output.snapshots.every,
                        1.0 / steps_per_cycle
                    ),
                ));
            }
            if output.snapshots.from > cycles_run {
                return Err(c.bad(
                    "output.snapshot_from",
                    format!(
                        "the drive runs {cycles_run} cycles (warm-up + measure): no frame would be taken"
                    ),
                ));
            }
        }

        // Memory first: a count the machine cannot hold is the reason, whatever else is wrong.
        let mem = MemoryEstimate::of(count, &radius, run.skin, &output, &run);
        let machine = if ran { None } else { machine_memory() };
        if let Err((key, reason)) = mem.check(machine) {
            // A mixture's disks are counted by its species.
            let key = match key {
                "particles.count" if !species.is_empty() => "particles.species",
                k => k,
            };
            return Err(c.bad(key, reason));
        }
        if initial.is_none() && species.is_empty() {
            if let Err(reason) = radius.check_mass(count) {
                return Err(c.bad("particles.radius.mean", reason));
            }
        }
        // The smallest and largest disks of each kind must have a usable mass (1/m and 1/I
        // enter the step).
        let kinds: Vec<(f64, RadiusDist, String)> = if species.is_empty() {
            vec![(density, radius, "particles.density".into())]
        } else {
            species
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let key = format!("particles.species[{}].density", i + 1);
                    (s.density, s.radius, key)
                })
                .collect()
        };
        for (rho, r, key) in &kinds {
            for (a, which) in [(r.smallest(), "smallest"), (r.max, "largest")] {
                let m = rho * std::f64::consts::PI * a * a;
                let inv_inertia = 2.0 / (m * a * a);
                if !(m.is_finite() && m > 0.0 && inv_inertia.is_finite()) {
                    let mut e = c.bad(
                        key,
                        format!(
                            "the {which} disk (a = {a:e} cm) has mass {m:e} g and 1/I = {inv_inertia:e} 1/(g cm^2): not positive finite numbers"
                        ),
                    );
                    if !species.is_empty() {
                        e.value = format!("{rho}");
                    }
                    return Err(e);
                }
            }
        }
        let h = raw.theory;
        let theory = TheoryParams {
            t: c.positive("theory.t", h.t)?,
            q: c.positive("theory.q", h.q)?,
            r: c.positive("theory.r", h.r)?,
            gamma: {
                let x = c.number("theory.gamma", h.gamma)?;
                (x >= 0.0).then_some(x)
            },
            e_w: {
                let x = c.number("theory.e_w", h.e_w)?;
                if x >= 1.0 {
                    return Err(c.bad("theory.e_w", "must be < 1 (or < 0: from the contact law)"));
                }
                (x >= 0.0).then_some(x)
            },
            a: c.positive("theory.a", h.a)?,
        };
        if theory.gamma == Some(0.0) {
            return Err(c.bad(
                "theory.gamma",
                "must be > 0 (or < 0: 1 - e^2 from the contact law)",
            ));
        }

        // Cross-key checks: geometry the engine relies on.
        let cell = 2.0 * max + run.skin;
        if geometry.width < 2.0 * cell {
            return Err(c.bad(
                "box.width",
                format!(
                    "must be at least 2*(2*radius.max + run.skin) = {:.4} cm so each pair has one periodic image",
                    2.0 * cell
                ),
            ));
        }
        if run.skin > 2.0 * max {
            return Err(c.bad(
                "run.skin",
                format!("must not exceed 2*radius.max = {}", 2.0 * max),
            ));
        }
        if 2.0 * drive.amplitude >= geometry.height {
            return Err(c.bad(
                "drive.amplitude",
                format!(
                    "the plates' stroke 2A = {} cm must be smaller than box.height = {} cm",
                    2.0 * drive.amplitude,
                    geometry.height
                ),
            ));
        }
        let steps_per_sample = 1.0 / (drive.frequency * run.samples_per_cycle as f64 * run.dt);
        if steps_per_sample < 1.0 {
            return Err(c.bad(
                "run.samples_per_cycle",
                format!(
                    "one sample every {:.3} steps: needs at least one step per sample (lower it or run.dt)",
                    steps_per_sample
                ),
            ));
        }
        if let Some(state) = &initial {
            check_initial_in_box(&c, state, &geometry, run.max_overlap)?;
        }
        // Below the insertion band's height the bed is poured (run::protocol::build); below
        // the densest packing's it cannot fit at all.
        let need = insertion_height(count, &radius, geometry.width, drive.amplitude);
        if initial.is_none() && need >= geometry.height && geometry.gravity <= 0.0 {
            return Err(c.bad(
                "box.gravity",
                format!(
                    "the lid (box.height = {}) is below the {need:.4} cm the random insertion \
                     needs, so the bed is poured, which needs gravity > 0",
                    geometry.height
                ),
            ));
        }
        let least = densest_height(count, &radius, geometry.width, drive.amplitude);
        if initial.is_none() && least >= geometry.height {
            return Err(c.bad(
                "box.height",
                format!(
                    "the bed cannot fit: {count} disks need {least:.4} cm of height even at area \
                     fraction {DENSEST_PACKING} (raise box.height or box.width, or lower {})",
                    if species.is_empty() {
                        "particles.count"
                    } else {
                        "the species' counts"
                    }
                ),
            ));
        }

        let limit = DtLimit::for_particles(&parts, &law, &wall_law, run.integrator, impact);
        if !ran && (limit.dt_max.is_nan() || run.dt > limit.dt_max) {
            return Err(c.bad("run.dt", limit.refusal(run.dt)));
        }
        let steps_per_cycle = 1.0 / (drive.frequency * run.dt);
        let cycles = (run.warmup_cycles + run.measure_cycles) as f64;
        let total_steps = run.relax_steps as f64 + cycles * steps_per_cycle;
        if total_steps.is_nan() || total_steps > MAX_STEPS {
            let key = if steps_per_cycle > MAX_STEPS {
                "drive.frequency"
            } else {
                "run.measure_cycles"
            };
            return Err(c.bad(
                key,
                format!(
                    "the protocol would take {total_steps:.3e} steps ({steps_per_cycle:.3e} per cycle at run.dt = {:e} s), more than 2^53 (step counts and times stop being exact)",
                    run.dt
                ),
            ));
        }

        // Every key with its value, defaults included: the file still describes its run after a
        // default changes. The dampings and restitutions both, and the plates' constants,
        // resolved (a stored config gives both dampings and restitutions, which then agree).
        let mut table = src.with_defaults();
        // A restitution as given where it is the one the damping was found for (not
        // recomputed: a round trip may move its last bit).
        let resolved = |given: Option<f64>, e: f64| match given {
            Some(g) if (g - e).abs() <= 1e-9 => g,
            _ => e,
        };
        if let Some(toml::Value::Table(t)) = table.get_mut("contact") {
            let e = resolved(k.restitution, laws.restitution(&law, false)?);
            t.insert("gamma_n".into(), toml::Value::Float(gamma_n));
            t.insert("restitution".into(), toml::Value::Float(e));
            let e_w = resolved(w.restitution, laws.restitution(&wall_law, true)?);
            let mut wt = toml::Table::new();
            for (key, v) in [
                ("k_n", wall.k_n),
                ("k_s", wall.k_s),
                ("gamma_n", wall.gamma_n),
                ("mu", wall.mu),
                ("restitution", e_w),
            ] {
                wt.insert(key.into(), toml::Value::Float(v));
            }
            t.insert("wall".into(), toml::Value::Table(wt));
        }
        let effective_toml = toml::to_string(&table).unwrap_or_else(|_| text.to_string());

        Ok(Scene {
            particles: parts,
            contact,
            law,
            wall,
            wall_law,
            geometry,
            drive,
            run,
            output,
            theory,
            effective_toml,
        })
    }

    /// The scene with its `run.dt = "auto"` step chosen: `dt` (s) replaces the placeholder, the
    /// checks that depend on the step run again, and the effective TOML (what a run file stores)
    /// records the number, so that the stored scene reruns with exactly this step.
    /// The error says why, for a message that begins `run.dt = "auto": `.
    pub fn with_chosen_dt(mut self, dt: f64) -> Result<Scene, String> {
        if self.run.dt_rule != DtRule::Auto {
            return Err("the step is not to be chosen (run.dt is a number)".into());
        }
        if !(dt > 0.0 && dt <= self.run.dt) {
            return Err(format!(
                "the chosen step {dt:e} s is not within (0, {:e}] s (half the stability limit)",
                self.run.dt
            ));
        }
        let steps_per_sample =
            1.0 / (self.drive.frequency * self.run.samples_per_cycle as f64 * dt);
        let cycles = (self.run.warmup_cycles + self.run.measure_cycles) as f64;
        let total = self.run.relax_steps as f64 + cycles / (self.drive.frequency * dt);
        if steps_per_sample < 1.0 {
            return Err(format!(
                "the chosen step {dt:e} s gives one sample every {steps_per_sample:.3} steps: lower run.samples_per_cycle"
            ));
        }
        if total > MAX_STEPS {
            return Err(format!(
                "at the chosen step {dt:e} s the protocol would take {total:.3e} steps, more than 2^53"
            ));
        }
        self.run.dt = dt;
        self.run.dt_rule = DtRule::Chosen;
        if let Ok(mut t) = self.effective_toml.parse::<toml::Table>() {
            if let Some(toml::Value::Table(r)) = t.get_mut("run") {
                r.insert("dt".into(), toml::Value::Float(dt));
                r.insert("tolerance".into(), toml::Value::Float(self.run.tolerance));
            }
            if let Ok(s) = toml::to_string(&t) {
                self.effective_toml = s;
            }
        }
        Ok(self)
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

/// The refusal of the first of `keys` given, which `by` (how the disks are given instead)
/// replaces: `particles.count = 5: not used with BY: remove it`.
fn refuse_replaced(c: &Check, keys: &[&str], by: &str) -> Result<(), ConfigError> {
    match keys.iter().find(|k| c.src.lookup(k).is_some()) {
        Some(key) => Err(c.bad(key, format!("not used with {by}: remove it"))),
        None => Ok(()),
    }
}

/// Keys the species replace: refused beside `[[particles.species]]`.
const REPLACED_BY_SPECIES: [&str; 6] = [
    "particles.count",
    "particles.density",
    "particles.radius.mean",
    "particles.radius.std",
    "particles.radius.min",
    "particles.radius.max",
];

/// The species of `[[particles.species]]`, validated: each a count ≥ 1, a positive density and
/// radius (a number, or a distribution with mass inside its interval), a name fit for an HDF5
/// dataset and unlike the others'. Refused beside the keys they replace; each error names the
/// table (numbered from 1) and its key, `particles.species[2].density`.
fn read_species(c: &Check, raw: Vec<RawSpecies>) -> Result<Vec<Species>, ConfigError> {
    const KEY: &str = "particles.species";
    refuse_replaced(
        c,
        &REPLACED_BY_SPECIES,
        &format!("[[{KEY}]] (each species gives its own)"),
    )?;
    if raw.is_empty() {
        return Err(c.bad(KEY, "needs at least one [[particles.species]] table"));
    }
    let bad = |key: String, value: String, reason: String| ConfigError {
        origin: c.src.origin(KEY),
        key,
        value,
        reason,
    };
    let number = |key: String, v: Option<f64>| -> Result<f64, ConfigError> {
        match v {
            None => Err(bad(
                key,
                "<missing>".into(),
                "required key is missing".into(),
            )),
            Some(x) if !(x.is_finite() && x > 0.0) => Err(bad(
                key,
                format!("{x}"),
                "must be a finite number > 0".into(),
            )),
            Some(x) => Ok(x),
        }
    };
    let mut out: Vec<Species> = Vec::with_capacity(raw.len());
    let mut total: u64 = 0;
    for (i, s) in raw.into_iter().enumerate() {
        let at = |leaf: &str| format!("{KEY}[{}].{leaf}", i + 1);
        let count = match s.count {
            None => {
                return Err(bad(
                    at("count"),
                    "<missing>".into(),
                    "required key is missing".into(),
                ))
            }
            Some(n) if n < 1 || n as u64 > MAX_PARTICLES => {
                return Err(bad(
                    at("count"),
                    n.to_string(),
                    format!("must be an integer in [1, {MAX_PARTICLES}]"),
                ))
            }
            Some(n) => n as usize,
        };
        total += count as u64;
        if total > MAX_PARTICLES {
            return Err(bad(
                at("count"),
                count.to_string(),
                format!("the species hold {total} disks in all, more than {MAX_PARTICLES}"),
            ));
        }
        let density = number(at("density"), s.density)?;
        let radius = match s.radius {
            None => {
                return Err(bad(
                    at("radius"),
                    "<missing>".into(),
                    "required key is missing".into(),
                ))
            }
            Some(RawSpeciesRadius::One(a)) => {
                let a = number(at("radius"), Some(a))?;
                RadiusDist {
                    mean: a,
                    std: 0.0,
                    min: a,
                    max: a,
                }
            }
            Some(RawSpeciesRadius::Dist(r)) => {
                let mean = number(at("radius.mean"), r.mean)?;
                let std = match r.std {
                    None => {
                        return Err(bad(
                            at("radius.std"),
                            "<missing>".into(),
                            "required key is missing".into(),
                        ))
                    }
                    Some(x) if !(x.is_finite() && x >= 0.0) => {
                        return Err(bad(
                            at("radius.std"),
                            format!("{x}"),
                            "must be a finite number >= 0".into(),
                        ))
                    }
                    Some(x) => x,
                };
                let min = number(at("radius.min"), r.min)?;
                let max = number(at("radius.max"), r.max)?;
                if min > max {
                    return Err(bad(
                        at("radius.min"),
                        format!("{min}"),
                        format!("must not exceed radius.max = {max}"),
                    ));
                }
                let d = RadiusDist {
                    mean,
                    std,
                    min,
                    max,
                };
                d.check_mass(count)
                    .map_err(|reason| bad(at("radius.mean"), format!("{mean}"), reason))?;
                d
            }
        };
        let name = match s.name {
            None => format!("species{}", i + 1),
            Some(n) => {
                let fit = !n.is_empty()
                    && n != "."
                    && n != ".."
                    && n.chars().all(|ch| ch.is_ascii_graphic() && ch != '/');
                if !fit {
                    return Err(bad(
                        at("name"),
                        format!("{n:?}"),
                        "must be a non-empty name of printable ASCII without '/' (it names /series/y_species/<name>)".into(),
                    ));
                }
                n
            }
        };
        out.push(Species {
            name,
            count,
            density,
            radius,
        });
    }
    // Names unique, the defaults (`species<k>`) included.
    for (i, s) in out.iter().enumerate() {
        if out[..i].iter().any(|o| o.name == s.name) {
            return Err(bad(
                format!("{KEY}[{}].name", i + 1),
                format!("{:?}", s.name),
                "another species has this name (unnamed species are species1, species2, ...)"
                    .into(),
            ));
        }
    }
    // The redraws of the whole bed, Σ N_s (1/p_s − 1), within the one budget.
    let redraws: Vec<f64> = out
        .iter()
        .map(|s| {
            if s.radius.std == 0.0 {
                0.0
            } else {
                s.count as f64 * (1.0 / s.radius.mass_inside() - 1.0)
            }
        })
        .collect();
    let total: f64 = redraws.iter().sum();
    if total > super::preflight::MAX_RADIUS_REDRAWS {
        let (worst, _) = redraws
            .iter()
            .enumerate()
            .fold(
                (0, f64::NEG_INFINITY),
                |b, (i, r)| if *r > b.1 { (i, *r) } else { b },
            );
        let s = &out[worst];
        return Err(bad(
            format!("{KEY}[{}].radius.mean", worst + 1),
            format!("{}", s.radius.mean),
            format!(
                "the species' radius intervals would need {total:.2e} redraws in all (at most {:e}; \
                 this species {:.2e}): widen its [min, max] or move its mean inside",
                super::preflight::MAX_RADIUS_REDRAWS,
                redraws[worst]
            ),
        ));
    }
    Ok(out)
}

/// The whole bed of a mixture as one kind of disk, for what looks at the bed as a whole (the
/// insertion band, the impact speed, the memory estimate, the field grid's height): the
/// count-weighted mean radius and spread (⟨a²⟩ = mean² + std² per species), the smallest and
/// largest bounds, and the density of the bed's area, Σ n ρ ⟨a²⟩ / Σ n ⟨a²⟩ (so N ρ π ⟨a²⟩ is
/// the bed's mass). The step's limit and the masses use each species' own values.
fn pooled(species: &[Species]) -> (f64, RadiusDist) {
    let n: f64 = species.iter().map(|s| s.count as f64).sum();
    let a2 = |s: &Species| s.radius.mean * s.radius.mean + s.radius.std * s.radius.std;
    let mean = species
        .iter()
        .map(|s| s.count as f64 * s.radius.mean)
        .sum::<f64>()
        / n;
    let mean_a2 = species.iter().map(|s| s.count as f64 * a2(s)).sum::<f64>() / n;
    let mass = species
        .iter()
        .map(|s| s.count as f64 * s.density * a2(s))
        .sum::<f64>();
    let radius = RadiusDist {
        mean,
        std: (mean_a2 - mean * mean).max(0.0).sqrt(),
        min: species
            .iter()
            .map(|s| s.radius.smallest())
            .fold(f64::INFINITY, f64::min),
        max: species.iter().map(|s| s.radius.max).fold(0.0, f64::max),
    };
    (mass / (n * mean_a2), radius)
}

/// Keys an initial state replaces: refused beside `particles.initial`.
const REPLACED_BY_INITIAL: [&str; 5] = [
    "particles.count",
    "particles.radius.mean",
    "particles.radius.std",
    "particles.radius.min",
    "particles.radius.max",
];

/// The initial state of `particles.initial = path`: the stored text when the scene comes from a
/// run file, else the file; refused beside the keys it replaces, or when unreadable or malformed
/// (the message names the file, line and column).
fn read_initial(
    c: &Check,
    path: &str,
    stored: Option<&str>,
) -> Result<super::initial::State, ConfigError> {
    const KEY: &str = "particles.initial";
    refuse_replaced(
        c,
        &REPLACED_BY_INITIAL,
        &format!("{KEY} (its file gives the disks and their radii)"),
    )?;
    let text = match stored {
        Some(t) => t.to_string(),
        None => std::fs::read_to_string(path)
            .map_err(|e| c.bad(KEY, format!("cannot read the file: {e}")))?,
    };
    let state = super::initial::State::parse(&text).map_err(|e| c.bad(KEY, e.to_string()))?;
    if state.len() as u64 > MAX_PARTICLES {
        return Err(c.bad(KEY, format!("more than {MAX_PARTICLES} disks")));
    }
    Ok(state)
}

/// The radius distribution an initial state stands for: its radii's mean, population standard
/// deviation, smallest and largest, cm.
fn state_radii(s: &super::initial::State) -> RadiusDist {
    let n = s.len() as f64;
    let mean = s.radius.iter().sum::<f64>() / n;
    let var = s
        .radius
        .iter()
        .map(|a| (a - mean) * (a - mean))
        .sum::<f64>()
        / n;
    RadiusDist {
        mean,
        std: var.sqrt(),
        min: s.radius.iter().cloned().fold(f64::INFINITY, f64::min),
        max: s.radius.iter().cloned().fold(0.0, f64::max),
    }
}

/// Every disk of an initial state inside the box (centre in [0, W) × (0, H), plates at rest at
/// 0 and H) and no overlap, with a plate or another disk, beyond `max_overlap` of a radius.
fn check_initial_in_box(
    c: &Check,
    s: &super::initial::State,
    g: &BoxGeom,
    max_overlap: f64,
) -> Result<(), ConfigError> {
    let bad = |i: usize, column: &str, reason: String| {
        c.bad(
            "particles.initial",
            format!("line {}, column {column}: {reason}", s.line[i]),
        )
    };
    let walls = g.sidewalls.on();
    for i in 0..s.len() {
        let (x, y, a) = (s.x[i], s.y[i], s.radius[i]);
        if !(0.0..g.width).contains(&x) {
            return Err(bad(
                i,
                "x",
                format!("{x} is outside [0, box.width = {})", g.width),
            ));
        }
        if !(y > 0.0 && y < g.height) {
            return Err(bad(
                i,
                "y",
                format!(
                    "{y} is outside (0, box.height = {}) between the plates",
                    g.height
                ),
            ));
        }
        let side = (a - x).max(a - (g.width - x)) / a;
        if walls && side > max_overlap {
            return Err(bad(
                i,
                "x",
                format!(
                    "the disk overlaps a sidewall by {side:.3} of its radius, more than run.max_overlap = {max_overlap}"
                ),
            ));
        }
        let plate = (a - y).max(a - (g.height - y)) / a;
        if plate > max_overlap {
            return Err(bad(
                i,
                "y",
                format!(
                    "the disk overlaps a plate by {plate:.3} of its radius, more than run.max_overlap = {max_overlap}"
                ),
            ));
        }
    }
    if let Some((i, j, ratio)) = s.worst_overlap_beyond(g.width, walls, max_overlap) {
        return Err(bad(
            j,
            "x",
            format!(
                "the disk overlaps the disk of line {} by {ratio:.3} of the smaller radius, more than run.max_overlap = {max_overlap}",
                s.line[i]
            ),
        ));
    }
    Ok(())
}

fn path_string(p: &Path) -> String {
    p.display().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::preflight::*;

    const BASE: &str = include_str!("../../configs/quick.toml");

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
    fn theory_table_defaults_and_validation() {
        let s = load(&[]).unwrap();
        assert_eq!((s.theory.t, s.theory.r, s.theory.a), (1.0, 1.0, 1.0));
        assert_eq!((s.theory.gamma, s.theory.e_w), (None, None));
        let s = load(&["theory.e_w=0.9", "theory.gamma=0.1", "theory.a=5"]).unwrap();
        assert_eq!(
            (s.theory.e_w, s.theory.gamma, s.theory.a),
            (Some(0.9), Some(0.1), 5.0)
        );
        assert_eq!(load(&["theory.e_w=1.2"]).unwrap_err().key, "theory.e_w");
        assert_eq!(load(&["theory.t=0"]).unwrap_err().key, "theory.t");
        assert_eq!(load(&["theory.gamma=0"]).unwrap_err().key, "theory.gamma");
        assert!(load(&["theory.b=1"])
            .unwrap_err()
            .to_string()
            .contains("theory.a"));
    }

    #[test]
    fn normal_cdf_matches_known_values() {
        assert!((normal_cdf(0.0) - 0.5).abs() < 1e-7);
        assert!((normal_cdf(1.96) - 0.975_002_1).abs() < 1e-6);
        assert!((normal_cdf(-1.0) - 0.158_655_25).abs() < 1e-6);
    }

    fn with_line(key_line: &str, replacement: &str) -> String {
        let mut found = false;
        let text: String = BASE
            .lines()
            .map(|l| {
                if l.trim_start().starts_with(key_line) && !found {
                    found = true;
                    replacement.to_string()
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        assert!(found, "{key_line} not in quick.toml");
        text
    }

    /// Every float key refuses NaN and ±inf, from `--set` and as TOML literals in the file, with
    /// the key named and one line.
    #[test]
    fn a_config_without_its_defaults_is_the_same_run_with_them() {
        // An older run file's config (no defaults listed) against today's effective TOML.
        let s = load(&[]).unwrap();
        let today: toml::Table = s.effective_toml.parse().unwrap();
        let older: toml::Table = BASE.parse().unwrap();
        assert!(today != older);
        assert!(today.get("theory").is_some() && older.get("theory").is_none());
        let mut older = with_schema_defaults(&older);
        // quick.toml's output.path as effective (paths are compared without it anyway).
        older["output"]["path"] = today["output"]["path"].clone();
        // The resolved keys (restitutions, the plates' constants) an older file lacks compare
        // as what that run used.
        assert_eq!(comparable(&today), comparable(&older));
        let mut other = older.clone();
        other["run"]["skin"] = toml::Value::Float(0.05);
        assert_ne!(comparable(&today), comparable(&other));
        let mut stiffer = today.clone();
        stiffer["contact"]["wall"]["k_n"] = toml::Value::Float(2e5);
        assert_ne!(comparable(&stiffer), comparable(&older));
    }

    #[test]
    fn nan_and_inf_are_refused_for_every_float_key() {
        for (key, kind, _) in SCHEMA {
            if !matches!(kind, Kind::Float | Kind::FloatOrAuto) {
                continue;
            }
            for v in ["nan", "inf", "-inf", "+inf", "-nan", "+nan"] {
                let e = load(&[&format!("{key}={v}")]).unwrap_err();
                assert_eq!(e.key, *key, "--set {key}={v}: {e}");
                assert_eq!(e.origin, Origin::Set);
                assert!(e.reason.contains("finite"), "{e}");
                assert!(!e.to_string().contains('\n'));
            }
        }
        // TOML literals in the file itself.
        for (line, key) in [
            ("k_n =", "contact.k_n"),
            ("dt =", "run.dt"),
            ("mean =", "particles.radius.mean"),
            ("amplitude =", "drive.amplitude"),
        ] {
            let short = key.rsplit('.').next().unwrap();
            for v in ["nan", "inf", "-inf"] {
                let text = with_line(line, &format!("{short} = {v}"));
                let e =
                    Scene::from_toml(&text, Origin::File("quick.toml".into()), &[]).unwrap_err();
                assert_eq!(e.key, key, "{e}");
                assert_eq!(e.origin, Origin::File("quick.toml".into()));
                assert!(e.to_string().starts_with("quick.toml: "), "{e}");
                assert!(e.reason.contains("finite"), "{e}");
            }
        }
    }

    /// A run file's stored config is read without this machine's memory check or today's dt
    /// policy: a run that was allowed where it ran can be analysed anywhere.
    #[test]
    fn a_stored_config_skips_machine_and_policy_checks() {
        let sets = vec!["run.dt=8e-5".to_string()];
        let e = Scene::from_toml(BASE, Origin::File("quick.toml".into()), &sets).unwrap_err();
        assert_eq!(e.key, "run.dt", "{e}");
        let stored = Origin::Stored("run.h5:/config".into());
        assert_eq!(
            Scene::from_toml(BASE, stored.clone(), &sets)
                .unwrap()
                .run
                .dt,
            8e-5
        );
        // Structural limits still hold: indices are u32.
        let huge = vec!["particles.count=4294967295".to_string()];
        assert!(Scene::from_toml(BASE, stored, &huge).is_err());
    }

    /// N beyond the machine's memory is refused, with the estimate in the message; the estimate's
    /// parts follow the layout (truth: 280 B per disk plus 36 B per pair, counted by hand from
    /// src/model/state.rs / src/engine/neighbor.rs / src/engine/step.rs; measured: a relaxed
    /// N = 10⁴ bed raised the process's peak RSS by 3.8 MB against an estimate of 3.8 MB, see
    /// RELIABILITY.md).
    #[test]
    fn count_beyond_memory_is_refused_with_the_estimate() {
        // At the skin the 1.95 pairs per disk were measured with (the default is now 0.04 cm).
        let e = load(&["particles.count=1000000000", "run.skin=0.02"]).unwrap_err();
        assert_eq!(e.key, "particles.count", "{e}");
        let msg = e.to_string();
        if let Some((limit, source)) = machine_memory() {
            assert!(limit < 3e11, "a test machine with more than 300 GB?");
            // 1e9 x (280 + 1.95 x 36) B = 3.5e11 B = 326 GiB.
            assert!(
                msg.contains("needs an estimated 326.") && msg.contains(source),
                "{msg}"
            );
        }
        // Beyond the u32 indices: refused whatever the machine.
        let e = load(&["particles.count=4294967295"]).unwrap_err();
        assert_eq!(e.key, "particles.count", "{e}");
        let s = load(&[]).unwrap();
        let big = MemoryEstimate::of(
            3_000_000_000,
            &s.particles.radius,
            s.run.skin,
            &s.output,
            &s.run,
        );
        let (key, reason) = big.check(None).unwrap_err();
        assert!(
            key == "particles.count" && reason.contains("u32"),
            "{reason}"
        );
        // The check itself, with a machine of a given size.
        let s = load(&["run.skin=0.02"]).unwrap();
        let est = MemoryEstimate::of(100, &s.particles.radius, s.run.skin, &s.output, &s.run);
        // 100 disks, 2000 samples of 56 B, 40 x 100 field cells of 56 B.
        let pairs = 0.5 * 0.84 * (0.2f64 + 0.02).powi(2) / (0.01 + 0.0004);
        let expect = 100.0 * (280.0 + pairs * 36.0) + 2000.0 * 56.0 + 4000.0 * 56.0;
        assert!((est.total() - expect).abs() < 1e-6 * expect, "{est:?}");
        assert!(est.check(Some((1e9, "test"))).is_ok());
        let (key, reason) = est.check(Some((1e5, "test"))).unwrap_err();
        assert_eq!(
            key, "output.y_bins",
            "the field grid is the largest part: {reason}"
        );
        assert!(
            reason.contains("needs an estimated 362.") && reason.contains("KiB"),
            "{reason}"
        );
        assert!(est.check(None).is_ok());
        // A field grid of 2^16 x 2^16 cells (240 GB) is refused by its key.
        let e = load(&["output.y_bins=65536", "output.phase_bins=65536"]).unwrap_err();
        assert_eq!(e.key, "output.y_bins", "{e}");
    }

    /// Truth: the standard normal tail Q(3.7) = 1.0780e-4, Q(3.8) = 7.2348e-5 (tables). With
    /// std = 0.01 and min = 0.05 a mean of 0.013 puts min 3.7 σ above the mean (accepted, p above
    /// 1e-4), 0.012 puts it 3.8 σ above (refused).
    #[test]
    fn radius_interval_without_mass_is_refused() {
        let at = |mean: f64| {
            load(&[
                &format!("particles.radius.mean={mean}"),
                "particles.radius.std=0.01",
            ])
        };
        let s = at(0.013).unwrap();
        assert!((s.particles.radius.mass_inside() - 1.0780e-4).abs() < 1e-6);
        let e = at(0.012).unwrap_err();
        assert_eq!(e.key, "particles.radius.mean", "{e}");
        assert!(
            e.reason.contains("7.2") && e.reason.contains("redrawn"),
            "{e}"
        );
        // Far away: the generator cannot even reach the interval (|z| <= 8.57).
        let e = load(&["particles.radius.mean=0.5"]).unwrap_err();
        assert_eq!(e.key, "particles.radius.mean", "{e}");
        // Monodisperse outside the interval.
        let e = load(&["particles.radius.std=0", "particles.radius.mean=0.2"]).unwrap_err();
        assert!(e.reason.contains("monodisperse"), "{e}");
        // Enough mass per disk, too many redraws for the bed: p = Q(3.09) ≈ 1.0e-3, so 2·10⁶
        // disks need ≈ 2·10⁹ redraws (refused), 100 disks 10⁵ (accepted).
        let r = RadiusDist {
            mean: 0.1,
            std: 0.01,
            min: 0.1309,
            max: 0.15,
        };
        assert!(r.check_mass(100).is_ok());
        let e = r.check_mass(2_000_000).unwrap_err();
        assert!(e.contains("redraws"), "{e}");
        // The generator's bound: √(−2 ln 2⁻⁵³).
        assert!((NORMAL_Z_MAX - (-2.0 * (0.5f64).powi(53).ln()).sqrt()).abs() < 1e-12);
    }

    /// The step is refused above the documented limit, per integrator. For quick.toml the
    /// stiffest contact is two disks of a = 0.05 cm (min; the mean minus 8.57 std is negative):
    /// m_e = ρπa²/2 = 3.927e-4 g, ω₀ = √(k_n/m_e) = 1.5958e4 1/s, t_c = π/ω_d ≈ 1.969e-4 s, so
    /// Gear-5 stops at 0.312 t_c = 6.14e-5 s and Verlet at 0.639 t_c = 1.258e-4 s.
    #[test]
    fn dt_above_the_stability_limit_is_refused() {
        let tc =
            std::f64::consts::PI / (1e5f64 / (0.5 * 0.1 * std::f64::consts::PI * 0.0025)).sqrt();
        for (integ, ratio) in [("gear5", 0.312), ("verlet", 0.639)] {
            let lim = ratio * tc;
            let i = format!("run.integrator=\"{integ}\"");
            let ok = load(&[
                &i,
                &format!("run.dt={}", 0.99 * lim),
                "run.samples_per_cycle=10",
            ]);
            assert!(ok.is_ok(), "{integ}: {:?}", ok.err());
            let e = load(&[
                &i,
                &format!("run.dt={}", 1.01 * lim),
                "run.samples_per_cycle=10",
            ])
            .unwrap_err();
            assert_eq!(e.key, "run.dt", "{e}");
            assert!(
                e.reason.contains("stability limit") && e.reason.contains(integ),
                "{e}"
            );
        }
        // Verlet takes a step Gear-5 refuses.
        assert!(load(&["run.dt=1e-4", "run.samples_per_cycle=10"]).is_err());
        assert!(load(&[
            "run.dt=1e-4",
            "run.samples_per_cycle=10",
            "run.integrator=\"verlet\""
        ])
        .is_ok());
    }

    /// A stroke 2A at least the plate separation is refused by the amplitude's key.
    #[test]
    fn amplitude_beyond_the_box_is_refused() {
        for a in ["5000", "6000", "1e300"] {
            let e = load(&[&format!("drive.amplitude={a}")]).unwrap_err();
            assert_eq!(e.key, "drive.amplitude", "{e}");
            assert!(e.reason.contains("box.height"), "{e}");
        }
        assert!(load(&["drive.amplitude=0.05"]).is_ok());
    }

    /// A frequency so low that one cycle is more than 2^53 steps is refused (it used to overflow
    /// `protocol::derive`'s step count).
    #[test]
    fn endless_protocol_is_refused() {
        let e = load(&["drive.frequency=1e-300"]).unwrap_err();
        assert_eq!(e.key, "drive.frequency", "{e}");
        let e = load(&["drive.frequency=1e-3", "run.measure_cycles=1000000000"]).unwrap_err();
        assert_eq!(e.key, "run.measure_cycles", "{e}");
    }

    /// A disk mass that underflows (or an inertia that overflows) is refused.
    #[test]
    fn unusable_disk_mass_is_refused() {
        let e = load(&["particles.density=1e-320"]).unwrap_err();
        assert_eq!(e.key, "particles.density", "{e}");
    }

    /// Messages stay on one line whatever the key or value holds, and long values are shortened.
    #[test]
    fn messages_are_one_line() {
        let e = load(&["contact.k_n\nx=1"]).unwrap_err();
        let msg = e.to_string();
        assert!(
            !msg.contains('\n') && msg.contains("contact.k_n\\nx"),
            "{msg}"
        );
        // Two TOML statements are not one value: kept as text, refused by type.
        let e = load(&["run.dt=1e-6\n[evil]"]).unwrap_err();
        assert_eq!(e.key, "run.dt");
        assert!(
            e.reason.contains("expected a number") && !e.to_string().contains('\n'),
            "{e}"
        );
        let long = "x".repeat(100_000);
        let e = load(&[&format!("output.path={long}"), "run.dt=\"a\""]).unwrap_err();
        assert!(e.to_string().len() < 400, "{}", e.to_string().len());
        let e = load(&[&format!("run.dt=\"{long}\"")]).unwrap_err();
        assert!(e.to_string().contains("(100002 characters)"), "{e}");
        let e = Scene::from_toml("[a\nb", Origin::File("bad\nname.toml".into()), &[]).unwrap_err();
        assert!(!e.to_string().contains('\n'), "{e}");
        assert!(e.to_string().contains("not valid TOML"), "{e}");
    }

    /// Tables nested far deeper than any key are refused by name, without walking them.
    #[test]
    fn deep_nesting_is_refused_by_name() {
        let deep = format!("{} = 1", vec!["a"; 50].join("."));
        let e = Scene::from_toml(&format!("{deep}\n{BASE}"), Origin::Default, &[]).unwrap_err();
        assert_eq!(e.key, "a.a.a", "{e}");
        // Deeper than the TOML parser's own nesting limit: a parse error, not a stack overflow.
        let deep = format!("{} = 1", vec!["a"; 100_000].join("."));
        let e = Scene::from_toml(&format!("{deep}\n{BASE}"), Origin::Default, &[]).unwrap_err();
        assert!(
            e.key.is_empty() && e.reason.contains("not valid TOML"),
            "{e}"
        );
        let e = load(&[&format!(
            "particles.radius.mean.{}=1",
            vec!["x"; 500].join(".")
        )])
        .unwrap_err();
        assert!(e.key.starts_with("particles.radius.mean"), "{e}");
    }
}
