//! Parameter sweeps: a base scene, a grid of overrides, one run per point, resumable, shardable.
//!
//! # The sweep file (TOML)
//!
//! ```toml
//! base = "lee_A0.01_f100.toml"      # the base scene, relative to the sweep file
//! out = "out/fig1"                  # output directory, relative to the working directory
//!                                   # (default: out/<sweep file stem>)
//! [grid]                            # dotted scene keys (the keys of --set) → value lists
//! "run.seed" = [1, 2, 3]
//! "run.measure_cycles" = 100        # a single value: a fixed override of every point
//!
//! [[points]]                        # optional blocks, each its own small grid
//! "drive.frequency" = 20
//! "drive.amplitude" = [0.025, 0.05]
//!
//! [slurm]                           # optional: `--emit-slurm` writes `#SBATCH --KEY=VALUE`
//! time = "00:30:00"                 # for every key except `array_tasks` (the number of
//! array_tasks = 8                   # shards; default one per point)
//! ```
//!
//! Values are TOML values, applied exactly as `--set KEY=VALUE` would apply them (same keys,
//! same validation, see [`crate::scene::config`]). `output.path` cannot be swept: the sweep names files.
//!
//! # Expansion order (stable, documented)
//!
//! The points are the union over the `[[points]]` blocks, in file order (one empty block when
//! there are none), of the Cartesian product of the block's keys together with the `[grid]` keys
//! (a key in both is an error). Within a block the keys are sorted by name (byte order) and
//! expanded like an odometer: the last key varies fastest, each list in the order written. The
//! point's **index** is its position in this order, starting at 0; it never depends on how the
//! file is formatted, only on its content.
//!
//! # Names and seeds
//!
//! A point's file is `<out>/<name>.h5`. The name joins `<key><value>` with `_` for every key
//! that takes more than one value across the sweep, keys sorted by name, where `<key>` is the
//! last part of the dotted key (the whole key with `.` → `-` when two swept keys share a last
//! part) and `<value>` the number in shortest form (`amplitude0.01_frequency100_seed2`). A sweep
//! of one point is named `point`. Names must be unique.
//!
//! The seed of a point is its `run.seed` value: swept (samples = `"run.seed" = [1, 2, 3]`),
//! fixed in `[grid]`, or else the base scene's. So a point's run is the same whatever sweep,
//! shard or order it runs in.
//!
//! # Safety
//!
//! A run writes `<name>.h5.part` and renames it to `<name>.h5` only after its `complete`
//! attribute is written. A point is *done* when `<name>.h5` is a complete run of the same
//! configuration; done points are skipped, anything else is (re)run, and a complete file is
//! never overwritten except with `force`. A complete file of a different configuration (the
//! sweep or base was edited) stops the sweep before anything runs, unless `force`.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use crate::io::runfile::{RunFile, Status};
use crate::io::tables::{self, Column, ColumnData};
use crate::io::writer::H5Writer;
use crate::run::checkpoint;
use crate::run::lifecycle::{self, Ended};
use crate::run::protocol::{self, Silent};
use crate::scene::config::{leaf_paths as leaves, Scene};

/// A sweep that cannot be used: one line naming the file, and where possible the point and key.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct SweepError(pub String);

fn bad(path: &Path, msg: impl fmt::Display) -> SweepError {
    SweepError(format!("{}: {msg}", path.display()))
}

/// One point of a sweep.
#[derive(Debug, Clone)]
pub struct Point {
    /// Position in the expansion order, from 0.
    pub index: usize,
    /// File stem, from the swept keys and values.
    pub name: String,
    /// Every override of this point (`[grid]` and its `[[points]]` block), sorted by key.
    pub values: Vec<(String, toml::Value)>,
    /// The validated scene, with `output.path` = the point's final file.
    pub scene: Scene,
}

impl Point {
    /// The final output file, `<out>/<name>.h5`.
    pub fn path(&self) -> &Path {
        &self.scene.output.path
    }

    /// The temporary file a run writes before renaming, `<out>/<name>.h5.part`.
    pub fn part_path(&self) -> PathBuf {
        crate::io::publish::part_path(self.path())
    }

    /// Cost estimate used to start long runs first: particle-steps of the protocol.
    pub fn cost(&self) -> f64 {
        protocol::derive(&self.scene).total_steps as f64 * self.scene.particles.count as f64
    }
}

/// `[slurm]` of a sweep file.
#[derive(Debug, Clone, PartialEq)]
pub struct Slurm {
    /// Number of array tasks (shards), 1 ..= number of points.
    pub array_tasks: usize,
    /// `(option, value)` pairs written as `#SBATCH --option=value`, sorted by option.
    pub options: Vec<(String, String)>,
}

/// A loaded, fully validated sweep.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The sweep file.
    pub path: PathBuf,
    /// The base scene file (resolved against the sweep file's directory).
    pub base: PathBuf,
    /// Output directory.
    pub out_dir: PathBuf,
    /// The keys that take more than one value (they name the points), sorted.
    pub swept: Vec<String>,
    /// The points, in expansion order.
    pub points: Vec<Point>,
    /// Cluster settings.
    pub slurm: Slurm,
    /// `--set KEY=VALUE` overrides applied to every point before the point's own values (the
    /// same on every shard and in the emitted Slurm script).
    pub sets: Vec<String>,
}

/// A key's values: a list, or one value.
fn value_list(
    path: &Path,
    section: &str,
    key: &str,
    v: &toml::Value,
) -> Result<Vec<toml::Value>, SweepError> {
    let list = match v {
        toml::Value::Array(a) => a.clone(),
        other => vec![other.clone()],
    };
    if list.is_empty() {
        return Err(bad(path, format!("{section}: {key} = []: empty list")));
    }
    if let Some(x) = list
        .iter()
        .find(|x| matches!(x, toml::Value::Array(_) | toml::Value::Table(_)))
    {
        return Err(bad(
            path,
            format!("{section}: {key} = {x}: expected a number, boolean or string per point"),
        ));
    }
    if key == "output.path" {
        return Err(bad(
            path,
            format!("{section}: output.path: the sweep names its files; set `out` instead"),
        ));
    }
    Ok(list)
}

/// Shortest readable form of a value for file names.
fn name_value(v: &toml::Value) -> String {
    let raw = match v {
        toml::Value::Integer(i) => i.to_string(),
        toml::Value::Float(x) => format!("{x}"),
        toml::Value::Boolean(b) => b.to_string(),
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    };
    raw.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '+') {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// Short names of the swept keys: the last dotted part, or the whole key when ambiguous.
fn short_names(swept: &[String]) -> BTreeMap<String, String> {
    let last = |k: &str| k.rsplit('.').next().unwrap_or(k).to_string();
    swept
        .iter()
        .map(|k| {
            let clash = swept.iter().filter(|o| last(o) == last(k)).count() > 1;
            let s = if clash { k.replace('.', "-") } else { last(k) };
            (k.clone(), s)
        })
        .collect()
}

/// `[slurm]` → resource options.
fn parse_slurm(path: &Path, t: Option<&toml::Value>, points: usize) -> Result<Slurm, SweepError> {
    let mut s = Slurm {
        array_tasks: points,
        options: Vec::new(),
    };
    let Some(t) = t else { return Ok(s) };
    let t = t
        .as_table()
        .ok_or_else(|| bad(path, "slurm: expected a table"))?;
    for (k, v) in t {
        if k == "array_tasks" {
            let n = v.as_integer().filter(|n| *n >= 1).ok_or_else(|| {
                bad(
                    path,
                    format!("slurm.array_tasks = {v}: expected an integer >= 1"),
                )
            })?;
            s.array_tasks = (n as usize).min(points);
            continue;
        }
        if k.is_empty()
            || !k
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-' || c == '_')
        {
            return Err(bad(
                path,
                format!("slurm.{k}: not an sbatch option name (letters, digits, - and _)"),
            ));
        }
        if k == "array" || k == "output" || k == "job-name" {
            return Err(bad(
                path,
                format!("slurm.{k}: set by grainbox (use array_tasks for the number of tasks)"),
            ));
        }
        let val = match v {
            toml::Value::String(x) => x.clone(),
            toml::Value::Integer(i) => i.to_string(),
            toml::Value::Float(x) => x.to_string(),
            _ => {
                return Err(bad(
                    path,
                    format!("slurm.{k} = {v}: expected a string or a number"),
                ))
            }
        };
        if val.contains(['\n', '\r']) {
            return Err(bad(path, format!("slurm.{k}: value spans lines")));
        }
        s.options.push((k.replace('_', "-"), val));
    }
    s.options.sort();
    Ok(s)
}

impl Plan {
    /// Read a sweep file, expand its points and validate every point's scene. `out` overrides
    /// the file's `out`. Nothing is run or written.
    pub fn load(path: &Path, out: Option<&Path>) -> Result<Plan, SweepError> {
        Plan::load_with(path, out, &[])
    }

    /// [`Plan::load`] with `--set KEY=VALUE` overrides applied to every point (before the point's
    /// own values). A key the sweep varies cannot also be set for all points.
    pub fn load_with(path: &Path, out: Option<&Path>, sets: &[String]) -> Result<Plan, SweepError> {
        let text =
            std::fs::read_to_string(path).map_err(|e| bad(path, format!("cannot read: {e}")))?;
        let doc = text.parse::<toml::Table>().map_err(|e| {
            bad(
                path,
                format!(
                    "not valid TOML: {}",
                    e.to_string().lines().next().unwrap_or("parse error")
                ),
            )
        })?;
        for k in doc.keys() {
            if !matches!(k.as_str(), "base" | "out" | "grid" | "points" | "slurm") {
                return Err(bad(
                    path,
                    format!("{k}: unknown key; known: base, out, [grid], [[points]], [slurm]"),
                ));
            }
        }
        let base_rel = doc
            .get("base")
            .and_then(|v| v.as_str())
            .ok_or_else(|| bad(path, "base: required string (the base scene file)"))?;
        let dir = path.parent().unwrap_or(Path::new(""));
        let base = dir.join(base_rel);
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "sweep".into());
        let out_dir = match (out, doc.get("out")) {
            (Some(o), _) => o.to_path_buf(),
            (None, None) => PathBuf::from("out").join(&stem),
            (None, Some(toml::Value::String(s))) if !s.is_empty() => PathBuf::from(s),
            (None, Some(v)) => return Err(bad(path, format!("out = {v}: expected a directory"))),
        };

        let mut grid = Vec::new();
        if let Some(g) = doc.get("grid") {
            let g = g
                .as_table()
                .ok_or_else(|| bad(path, "grid: expected a table"))?;
            leaves("", g, &mut grid);
        }
        let grid: Vec<(String, Vec<toml::Value>)> = grid
            .iter()
            .map(|(k, v)| Ok((k.clone(), value_list(path, "grid", k, v)?)))
            .collect::<Result<_, SweepError>>()?;
        let blocks: Vec<toml::Table> = match doc.get("points") {
            None => vec![toml::Table::new()],
            Some(toml::Value::Array(a)) if !a.is_empty() => a
                .iter()
                .enumerate()
                .map(|(i, b)| {
                    b.as_table().cloned().ok_or_else(|| {
                        bad(
                            path,
                            format!("points #{}: expected a table ([[points]])", i + 1),
                        )
                    })
                })
                .collect::<Result<_, _>>()?,
            Some(_) => return Err(bad(path, "points: expected [[points]] tables")),
        };

        // Expand: per block, keys sorted, odometer with the last key fastest.
        let mut raw: Vec<Vec<(String, toml::Value)>> = Vec::new();
        for (b, block) in blocks.iter().enumerate() {
            let section = format!("points #{}", b + 1);
            let mut lv = Vec::new();
            leaves("", block, &mut lv);
            let mut keys: BTreeMap<String, Vec<toml::Value>> = BTreeMap::new();
            for (k, v) in &lv {
                if grid.iter().any(|(g, _)| g == k) {
                    return Err(bad(
                        path,
                        format!("{k}: set both in [grid] and in {section}"),
                    ));
                }
                keys.insert(k.clone(), value_list(path, &section, k, v)?);
            }
            for (k, v) in &grid {
                keys.insert(k.clone(), v.clone());
            }
            let keys: Vec<(String, Vec<toml::Value>)> = keys.into_iter().collect();
            let mut digit = vec![0usize; keys.len()];
            'odometer: loop {
                raw.push(
                    keys.iter()
                        .zip(&digit)
                        .map(|((k, vals), &d)| (k.clone(), vals[d].clone()))
                        .collect(),
                );
                for pos in (0..keys.len()).rev() {
                    digit[pos] += 1;
                    if digit[pos] < keys[pos].1.len() {
                        continue 'odometer;
                    }
                    digit[pos] = 0;
                }
                break;
            }
        }

        // Swept keys: those with more than one distinct value across the points (a key missing
        // from some block counts as taking the base's value there).
        let mut seen: BTreeMap<String, Vec<String>> = BTreeMap::new();
        for p in &raw {
            for (k, v) in p {
                let e = seen.entry(k.clone()).or_default();
                let s = v.to_string();
                if !e.contains(&s) {
                    e.push(s);
                }
            }
        }
        let swept: Vec<String> = seen
            .iter()
            .filter(|(k, vals)| {
                vals.len() > 1 || raw.iter().any(|p| !p.iter().any(|(q, _)| q == *k))
            })
            .map(|(k, _)| k.clone())
            .collect();
        let short = short_names(&swept);
        for kv in sets {
            let key = kv.split_once('=').map_or(kv.as_str(), |(k, _)| k).trim();
            if seen.contains_key(key) {
                return Err(bad(
                    path,
                    format!(
                        "--set {kv}: the sweep gives {key} per point; change it in the sweep file"
                    ),
                ));
            }
            if key == "output.path" {
                return Err(bad(
                    path,
                    format!("--set {kv}: the sweep names its files; use --out for the directory"),
                ));
            }
        }

        let mut points = Vec::with_capacity(raw.len());
        let mut names: BTreeMap<String, usize> = BTreeMap::new();
        for (index, values) in raw.into_iter().enumerate() {
            let parts: Vec<String> = swept
                .iter()
                .map(|k| match values.iter().find(|(q, _)| q == k) {
                    Some((_, v)) => format!("{}{}", short[k], name_value(v)),
                    None => format!("{}base", short[k]),
                })
                .collect();
            let name = if parts.is_empty() {
                "point".to_string()
            } else {
                parts.join("_")
            };
            if let Some(other) = names.insert(name.clone(), index) {
                return Err(bad(
                    path,
                    format!(
                        "points {other} and {index} are both named {name}: the same point twice"
                    ),
                ));
            }
            let file = out_dir.join(format!("{name}.h5"));
            let mut point_sets: Vec<String> = sets.to_vec();
            point_sets.extend(values.iter().map(|(k, v)| format!("{k}={v}")));
            let mut sets = point_sets;
            sets.push(format!(
                "output.path={}",
                toml::Value::String(file.display().to_string())
            ));
            let scene = Scene::load(&base, &sets).map_err(|e| {
                let what = if matches!(e.origin, crate::scene::config::Origin::Set) {
                    format!("{} = {}: {}", e.key, e.value, e.reason)
                } else {
                    e.to_string()
                };
                bad(path, format!("point {index} ({name}): {what}"))
            })?;
            // `run.dt = "auto"`: chosen once per distinct law and disks (the points share it).
            let (scene, _) = crate::study::timestep::resolve(scene)
                .map_err(|e| bad(path, format!("point {index} ({name}): {e}")))?;
            if scene.output.final_state.is_some() {
                return Err(bad(
                    path,
                    "output.final_state: one file per run, which a sweep's points would share: \
                     write final states from single runs (grainbox run)"
                        .to_string(),
                ));
            }
            points.push(Point {
                index,
                name,
                values,
                scene,
            });
        }
        let slurm = parse_slurm(path, doc.get("slurm"), points.len())?;
        Ok(Plan {
            sets: sets.to_vec(),
            path: path.to_path_buf(),
            base,
            out_dir,
            swept,
            points,
            slurm,
        })
    }

    /// The points of one shard, in index order (all points without a shard).
    pub fn shard(&self, shard: Option<Shard>) -> Vec<&Point> {
        self.points
            .iter()
            .filter(|p| shard.is_none_or(|s| s.contains(p.index)))
            .collect()
    }
}

/// `--shard i/n`: the points whose index ≡ i (mod n).
///
/// `i` is 0-based, 0 ≤ i < n; `i = n` is accepted and means 0, so that both Slurm conventions,
/// `--array=0-(n-1)` and `--array=1-n`, with `--shard $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT`,
/// cover every point exactly once.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Residue, 0 ≤ index < count.
    pub index: usize,
    /// Number of shards, ≥ 1.
    pub count: usize,
}

impl Shard {
    /// Whether point `index` belongs to this shard.
    pub fn contains(&self, index: usize) -> bool {
        index % self.count == self.index
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Shard, String> {
        let err = || format!("--shard {s}: expected i/n with integers 0 <= i <= n, n >= 1");
        let (i, n) = s.split_once('/').ok_or_else(err)?;
        let i: usize = i.trim().parse().map_err(|_| err())?;
        let n: usize = n.trim().parse().map_err(|_| err())?;
        if n == 0 || i > n {
            return Err(err());
        }
        Ok(Shard {
            index: i % n,
            count: n,
        })
    }
}

/// How to run a sweep.
#[derive(Debug, Clone)]
pub struct Options {
    /// Runs at once (rayon workers), ≥ 1.
    pub jobs: usize,
    /// Only this shard's points.
    pub shard: Option<Shard>,
    /// Rerun points whose file is complete (replacing it only when the new run completes).
    pub force: bool,
    /// Set to stop (SIGINT/SIGTERM, [`crate::run::lifecycle::stop_on_signals`]): the running
    /// points stop at their next batch boundary with a checkpoint, no new point starts, and the
    /// next sweep resumes them.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

/// What happened to one point.
#[derive(Debug, Clone)]
pub struct PointResult {
    /// Point index.
    pub index: usize,
    /// Wall-clock time of the run, s.
    pub seconds: f64,
    /// What came of it, or the one-line reason it failed (its `.part` file keeps
    /// `complete = false`).
    pub outcome: Result<Outcome, String>,
}

/// What came of a point that did not fail.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Run here and complete.
    Ran,
    /// Not run here: another process is running it, or finished it meanwhile (the reason).
    Elsewhere(String),
}

/// Progress of a sweep, for the CLI's bar.
pub enum Event<'a> {
    /// About to run `to_run` points (`cost` particle-steps in all); `skipped` are done already.
    Start {
        /// Points that will run.
        to_run: usize,
        /// Points skipped because their file is complete.
        skipped: usize,
        /// Sum of [`Point::cost`] of the points that will run.
        cost: f64,
    },
    /// A point finished (or failed).
    Done {
        /// The point.
        point: &'a Point,
        /// Its result.
        result: &'a PointResult,
    },
}

/// The outcome of [`run`].
#[derive(Debug, Clone, Default)]
pub struct Report {
    /// Indices of the points skipped as complete.
    pub skipped: Vec<usize>,
    /// Every point taken up, in completion order (including those found running or done
    /// elsewhere when their turn came: [`Outcome::Elsewhere`]).
    pub ran: Vec<PointResult>,
}

impl Report {
    /// The points that failed.
    pub fn failed(&self) -> impl Iterator<Item = &PointResult> {
        self.ran.iter().filter(|r| r.outcome.is_err())
    }

    /// The points left to another process (running there, or completed there meanwhile).
    pub fn elsewhere(&self) -> impl Iterator<Item = &PointResult> {
        self.ran
            .iter()
            .filter(|r| matches!(r.outcome, Ok(Outcome::Elsewhere(_))))
    }
}

/// Whether a complete file holds this point's configuration (the stored effective TOML equals
/// the point's, compared as parsed tables) — apart from `output.path`, which says where the run
/// was written, not what was run: the same sweep reached with a relative or an absolute `--out`
/// (as `--emit-slurm` writes it) must recognise its own runs.
fn same_config(file: &RunFile, point: &Point) -> bool {
    let without_path = |mut t: toml::Table| {
        if let Some(toml::Value::Table(o)) = t.get_mut("output") {
            o.remove("path");
        }
        t
    };
    // Defaults filled in on both sides: a file written before its config listed them holds
    // the same run.
    let filled = crate::scene::config::comparable;
    point
        .scene
        .effective_toml
        .parse::<toml::Table>()
        .is_ok_and(|t| without_path(filled(&t)) == without_path(filled(&file.config)))
}

/// Run one point under its output's lock: `<name>.h5.part`, renamed to `<name>.h5` once
/// complete. A point another process holds (a second sweep on the same directory, a resubmitted
/// job array) is left to it; one that became complete while this sweep waited is not run again
/// (unless `force`). So two sweeps may share a directory point by point, and never write one
/// point twice at once.
pub fn run_point(
    point: &Point,
    force: bool,
    stop: Option<&std::sync::atomic::AtomicBool>,
) -> Result<Outcome, String> {
    let scene = &point.scene;
    crate::io::publish::ensure_parent(point.path())?;
    let _lock = match crate::io::publish::OutputLock::acquire(point.path()) {
        Ok(l) => l,
        Err(e @ crate::io::publish::LockError::Held { .. }) => {
            return Ok(Outcome::Elsewhere(e.to_string()))
        }
        Err(e) => return Err(e.to_string()),
    };
    if !force {
        if let Status::Complete(f) = RunFile::status(point.path()) {
            if same_config(&f, point) {
                return Ok(Outcome::Elsewhere(format!(
                    "{}: completed by another process meanwhile",
                    point.path().display()
                )));
            }
        }
    }
    // A point stopped by a signal (or killed) left its checkpoint: continue from it, bit for bit.
    let ckpt = checkpoint::path_for(point.path());
    let (start, _) = lifecycle::start(scene, &ckpt, true)
        .map_err(|e| format!("cannot resume {}: {e}", point.path().display()))?;
    let never = std::sync::atomic::AtomicBool::new(false);
    let stop = stop.unwrap_or(&never);
    let mut writer = H5Writer::create(point.path(), scene)?;
    let finished =
        match lifecycle::drive(scene, start, &ckpt, &mut writer, &mut Silent, stop, false) {
            Ok(f) => f,
            Err(Ended::Build(e)) => {
                let part = writer.path().to_path_buf();
                let _ = writer.abort(&e.to_string());
                let _ = std::fs::remove_file(&part);
                return Err(e.to_string());
            }
            Err(Ended::Run(e)) => return Err(writer.abort(&e.to_string())),
        };
    let outcome = finished.outcome;
    writer.finish(
        &outcome.field_values,
        &outcome.fields.bins,
        &outcome.fields.phase_edges(),
        &outcome.summary,
        outcome.steps,
        finished.wall_seconds,
    )?;
    let _ = std::fs::remove_file(&ckpt);
    Ok(Outcome::Ran)
}

/// Run a sweep's points (one shard's, with `opts.shard`) on `opts.jobs` rayon workers, longest
/// first; skips points already done (see the module docs). Refuses, before running anything, when
/// a complete file of another configuration sits at a point's path (unless `opts.force`).
/// Failed points are reported, not fatal: the others still run.
pub fn run(
    plan: &Plan,
    opts: &Options,
    progress: &(dyn Fn(Event) + Sync),
) -> Result<Report, SweepError> {
    let mut report = Report::default();
    let mut todo: Vec<&Point> = Vec::new();
    for p in plan.shard(opts.shard) {
        match RunFile::status(p.path()) {
            Status::Complete(f) if !opts.force => {
                if !same_config(&f, p) {
                    return Err(SweepError(format!(
                        "{}: point {} ({}): {} is a complete run of a different configuration \
                         (sweep or base scene changed?): move it away or use --force",
                        plan.path.display(),
                        p.index,
                        p.name,
                        p.path().display()
                    )));
                }
                report.skipped.push(p.index);
            }
            _ => todo.push(p),
        }
    }
    // Longest first: the sweep's makespan is then close to total / jobs.
    let costs: Vec<f64> = todo.iter().map(|p| p.cost()).collect();
    let mut order: Vec<usize> = (0..todo.len()).collect();
    order.sort_by(|&a, &b| costs[b].total_cmp(&costs[a]).then(a.cmp(&b)));
    progress(Event::Start {
        to_run: todo.len(),
        skipped: report.skipped.len(),
        cost: costs.iter().sum(),
    });
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .build()
        .map_err(|e| SweepError(format!("cannot start {} workers: {e}", opts.jobs)))?;
    let next = AtomicUsize::new(0);
    let done = Mutex::new(Vec::new());
    pool.scope(|s| {
        for _ in 0..opts.jobs.max(1).min(todo.len()) {
            s.spawn(|_| loop {
                // Stopped: no new point starts; the running ones checkpoint and end.
                if opts
                    .stop
                    .as_deref()
                    .is_some_and(|f| f.load(Ordering::SeqCst))
                {
                    break;
                }
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some(&i) = order.get(k) else { break };
                let point = todo[i];
                let t0 = Instant::now();
                // A bug in one run must not take the other points down with it.
                let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    run_point(point, opts.force, opts.stop.as_deref())
                }))
                .unwrap_or_else(|_| {
                    Err(format!(
                        "internal error (panic) while running; {} is incomplete",
                        point.part_path().display()
                    ))
                });
                let result = PointResult {
                    index: point.index,
                    seconds: t0.elapsed().as_secs_f64(),
                    outcome,
                };
                progress(Event::Done {
                    point,
                    result: &result,
                });
                done.lock().unwrap_or_else(|e| e.into_inner()).push(result);
            });
        }
    });
    report.ran = done.into_inner().unwrap_or_else(|e| e.into_inner());
    Ok(report)
}

fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// The `sbatch` job-array script of a sweep: `array_tasks` tasks, task t running
/// `grainbox sweep FILE --shard t/T` with `--jobs $SLURM_CPUS_PER_TASK` (1 when unset); the
/// array's first task submits `grainbox sweep FILE --summary` as a job that starts once every
/// task has ended (`--dependency=afterany`).
/// `exe` is the grainbox binary the cluster runs; `cwd` the directory it runs in (relative paths
/// of the sweep resolve there). Creates the output directory (sbatch needs it for the logs).
pub fn slurm_script(plan: &Plan, exe: &Path, cwd: &Path) -> Result<String, SweepError> {
    let abs = |p: &Path| {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            cwd.join(p)
        }
    };
    let out = abs(&plan.out_dir);
    std::fs::create_dir_all(&out)
        .map_err(|e| SweepError(format!("{}: cannot create directory: {e}", out.display())))?;
    let sweep = abs(&plan.path);
    let stem = plan
        .path
        .file_stem()
        .map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
    let n = plan.slurm.array_tasks;
    let mut s = String::from("#!/bin/bash\n");
    s.push_str(&format!("#SBATCH --job-name=grainbox-{stem}\n"));
    s.push_str(&format!("#SBATCH --array=0-{}\n", n - 1));
    s.push_str(&format!(
        "#SBATCH --output={}/slurm-%A_%a.out\n",
        out.display()
    ));
    for (k, v) in &plan.slurm.options {
        s.push_str(&format!("#SBATCH --{k}={v}\n"));
    }
    s.push_str(&format!(
        "# Written by grainbox {} (`grainbox sweep --emit-slurm`) from {}:\n\
         # {} points in {n} array tasks; point k runs in task k mod {n}; the first task submits\n\
         # the summary (summary.csv, summary_mean.csv, summary.h5) as a job that waits for the\n\
         # whole array. Resubmitting is safe: completed points are skipped.\n",
        crate::VERSION,
        sweep.display(),
        plan.points.len()
    ));
    s.push_str("set -euo pipefail\n");
    s.push_str(&format!("cd {}\n", sh_quote(&cwd.display().to_string())));
    let sets: String = plan
        .sets
        .iter()
        .map(|kv| format!(" --set {}", sh_quote(kv)))
        .collect();
    let (exe, sweep, out_q) = (
        sh_quote(&exe.display().to_string()),
        sh_quote(&sweep.display().to_string()),
        sh_quote(&out.display().to_string()),
    );
    // The summary as a job of its own that waits for the whole array (afterany: a failed point
    // must not cancel it; the summary names the points it misses). Submitted once, by the task
    // with the array's smallest index, whichever indexing the array uses.
    let summary = format!("{exe} sweep {sweep} --out {out_q}{sets} --summary");
    let options: String = plan
        .slurm
        .options
        .iter()
        .filter(|(k, _)| k.as_str() != "array")
        .map(|(k, v)| format!(" --{k}={}", sh_quote(v)))
        .collect();
    s.push_str(&format!(
        "if [ \"$SLURM_ARRAY_TASK_ID\" = \"${{SLURM_ARRAY_TASK_MIN:-0}}\" ]; then\n    \
         sbatch --dependency=afterany:\"$SLURM_ARRAY_JOB_ID\" --job-name=grainbox-{stem}-summary{options} \
         --output={}/slurm-%j-summary.out --wrap {} \\\n        \
         || echo \"grainbox: the summary job was not submitted; when the array is done run: {}\" >&2\n\
         fi\n",
        sh_quote(&out.display().to_string()),
        sh_quote(&format!("exec {summary}")),
        summary.replace('\\', "\\\\").replace('"', "\\\"").replace('$', "\\$").replace('`', "\\`"),
    ));
    s.push_str(&format!(
        "exec {exe} sweep {sweep} --out {out_q}{sets} --shard \"$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT\" --jobs \"${{SLURM_CPUS_PER_TASK:-1}}\"\n",
    ));
    Ok(s)
}

/// Swept keys whose values the summary's fixed columns hold already (`A`, `f`, `seed`).
const DUPLICATED_KEYS: [&str; 3] = ["drive.amplitude", "drive.frequency", "run.seed"];

/// The statistics of the summary table: `/summary` attribute stems and their units.
pub const SUMMARY_QUANTITIES: [(&str, &str); 4] = [
    ("y_exp", "cm"),
    ("v_y", "cm/s"),
    ("tau", "cm^2/s^2"),
    ("p_o", "dyn/cm"),
];

/// Units of a scene key for table headers (CGS; "1" dimensionless).
fn key_units(key: &str) -> &'static str {
    match key {
        "drive.amplitude"
        | "particles.radius.mean"
        | "particles.radius.std"
        | "particles.radius.min"
        | "particles.radius.max"
        | "box.width"
        | "box.height"
        | "run.skin"
        | "output.y_max" => "cm",
        "drive.frequency" => "Hz",
        "particles.density" => "g/cm^2",
        "contact.k_n" | "contact.k_s" | "contact.wall.k_n" | "contact.wall.k_s" => "dyn/cm",
        "contact.gamma_n" | "contact.wall.gamma_n" => "1/s",
        "box.gravity" => "cm/s^2",
        "run.dt" => "s",
        "run.relax_steps" => "steps",
        "run.warmup_cycles" | "run.measure_cycles" | "drive.tap_every" => "cycles",
        "drive.phase" => "rad",
        _ => "1",
    }
}

/// The sweep's result tables: a row per completed run, and the runs averaged over seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// A row per complete point of the same configuration, in index order: `index`, `name`,
    /// every swept key but those `A`, `f` and `seed` hold, `A` (cm), `f` (Hz), `x` = Af (cm/s),
    /// `Gamma`, `seed`, then `<q>_mean`, `<q>_std` (the fluctuation δq) for y_exp, v_y, tau, p_o.
    pub runs: Vec<Column>,
    /// A row per group of runs that differ only in `run.seed`: its `name` (the points' names
    /// without the seed), the swept keys but the seed, A, f and those they hold, A, f, x, Gamma,
    /// `seeds` (runs averaged), then for each statistic its mean over the seeds and
    /// `_se`, the standard error of that mean (sample std / √seeds; NaN for one seed).
    pub means: Vec<Column>,
    /// Indices of the points without a complete file.
    pub missing: Vec<usize>,
}

fn num(name: &str, units: &str, v: Vec<f64>) -> Column {
    Column {
        name: name.into(),
        units: units.into(),
        data: ColumnData::Num(v),
    }
}

/// A swept key's column: numbers when every value is a number, text otherwise.
fn key_column(key: &str, vals: &[Option<toml::Value>]) -> Column {
    let nums: Option<Vec<f64>> = vals
        .iter()
        .map(|v| match v {
            Some(toml::Value::Integer(i)) => Some(*i as f64),
            Some(toml::Value::Float(x)) => Some(*x),
            _ => None,
        })
        .collect();
    match nums {
        Some(v) => num(key, key_units(key), v),
        None => Column {
            name: key.into(),
            units: String::new(),
            data: ColumnData::Text(
                vals.iter()
                    .map(|v| v.as_ref().map_or("base".into(), name_value))
                    .collect(),
            ),
        },
    }
}

/// Collect the summary tables from the completed files of every point (all shards).
pub fn summary(plan: &Plan) -> Result<Summary, SweepError> {
    struct Row<'a> {
        point: &'a Point,
        a: f64,
        f: f64,
        gamma: f64,
        seed: f64,
        stats: Vec<f64>,
    }
    let mut rows = Vec::new();
    let mut missing = Vec::new();
    for p in &plan.points {
        let file = match RunFile::status(p.path()) {
            Status::Complete(f) => f,
            _ => {
                missing.push(p.index);
                continue;
            }
        };
        if !same_config(&file, p) {
            return Err(SweepError(format!(
                "{}: point {} ({}): {} holds a different configuration",
                plan.path.display(),
                p.index,
                p.name,
                p.path().display()
            )));
        }
        let s = &file.summary;
        let get = |k: &str| {
            s.get(k)
                .copied()
                .ok_or_else(|| SweepError(format!("{}: /summary has no {k}", p.path().display())))
        };
        let mut stats = Vec::new();
        for (q, _) in SUMMARY_QUANTITIES {
            stats.push(get(&format!("{q}_mean"))?);
            stats.push(get(&format!("{q}_std"))?);
        }
        rows.push(Row {
            point: p,
            a: p.scene.drive.amplitude,
            f: p.scene.drive.frequency,
            // (`gamma` in files written before the attribute was renamed.)
            gamma: get("drive_Gamma").or_else(|_| get("gamma"))?,
            seed: file.seed as f64,
            stats,
        });
    }
    let value_of = |p: &Point, k: &str| {
        p.values
            .iter()
            .find(|(q, _)| q == k)
            .map(|(_, v)| v.clone())
    };
    let stat_names: Vec<(String, &str)> = SUMMARY_QUANTITIES
        .iter()
        .flat_map(|(q, u)| [(format!("{q}_mean"), *u), (format!("{q}_std"), *u)])
        .collect();

    let mut runs = vec![
        num(
            "index",
            "1",
            rows.iter().map(|r| r.point.index as f64).collect(),
        ),
        Column {
            name: "name".into(),
            units: String::new(),
            data: ColumnData::Text(rows.iter().map(|r| r.point.name.clone()).collect()),
        },
    ];
    // A swept key that the fixed columns A, f and seed already hold is not repeated.
    let own_column = |k: &str| !DUPLICATED_KEYS.contains(&k);
    for k in plan.swept.iter().filter(|k| own_column(k)) {
        let vals: Vec<_> = rows.iter().map(|r| value_of(r.point, k)).collect();
        runs.push(key_column(k, &vals));
    }
    runs.push(num("A", "cm", rows.iter().map(|r| r.a).collect()));
    runs.push(num("f", "Hz", rows.iter().map(|r| r.f).collect()));
    runs.push(num("x", "cm/s", rows.iter().map(|r| r.a * r.f).collect()));
    runs.push(num("Gamma", "1", rows.iter().map(|r| r.gamma).collect()));
    runs.push(num("seed", "1", rows.iter().map(|r| r.seed).collect()));
    for (j, (name, units)) in stat_names.iter().enumerate() {
        runs.push(num(name, units, rows.iter().map(|r| r.stats[j]).collect()));
    }

    // Group by every swept key except the seed, in order of first appearance.
    let group_keys: Vec<&String> = plan.swept.iter().filter(|k| *k != "run.seed").collect();
    let mut groups: Vec<(Vec<String>, Vec<&Row>)> = Vec::new();
    for r in &rows {
        let key: Vec<String> = group_keys
            .iter()
            .map(|k| value_of(r.point, k).map_or("base".into(), |v| v.to_string()))
            .collect();
        match groups.iter_mut().find(|(g, _)| *g == key) {
            Some((_, members)) => members.push(r),
            None => groups.push((key, vec![r])),
        }
    }
    // Each group named as its points are, without the seed.
    let short = short_names(&plan.swept);
    let group_name = |p: &Point| {
        let parts: Vec<String> = group_keys
            .iter()
            .map(|k| match value_of(p, k) {
                Some(v) => format!("{}{}", short[*k], name_value(&v)),
                None => format!("{}base", short[*k]),
            })
            .collect();
        if parts.is_empty() {
            "point".to_string()
        } else {
            parts.join("_")
        }
    };
    let mut means = vec![Column {
        name: "name".into(),
        units: String::new(),
        data: ColumnData::Text(groups.iter().map(|(_, m)| group_name(m[0].point)).collect()),
    }];
    for k in group_keys.iter().filter(|k| own_column(k)) {
        let vals: Vec<_> = groups
            .iter()
            .map(|(_, m)| value_of(m[0].point, k))
            .collect();
        means.push(key_column(k, &vals));
    }
    let first = |f: fn(&Row) -> f64| groups.iter().map(|(_, m)| f(m[0])).collect::<Vec<f64>>();
    means.push(num("A", "cm", first(|r| r.a)));
    means.push(num("f", "Hz", first(|r| r.f)));
    means.push(num("x", "cm/s", first(|r| r.a * r.f)));
    means.push(num("Gamma", "1", first(|r| r.gamma)));
    means.push(num(
        "seeds",
        "1",
        groups.iter().map(|(_, m)| m.len() as f64).collect(),
    ));
    for (j, (name, units)) in stat_names.iter().enumerate() {
        let (mut mean, mut se) = (Vec::new(), Vec::new());
        for (_, m) in &groups {
            let (mu, e) =
                mean_and_standard_error(&m.iter().map(|r| r.stats[j]).collect::<Vec<_>>());
            mean.push(mu);
            se.push(e);
        }
        means.push(num(name, units, mean));
        means.push(num(&format!("{name}_se"), units, se));
    }
    Ok(Summary {
        runs,
        means,
        missing,
    })
}

/// Mean of independent values and its standard error s/√n (s with n − 1); NaN error for n < 2.
pub fn mean_and_standard_error(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    if x.len() < 2 {
        return (mean, f64::NAN);
    }
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// Write `summary.csv` (runs), `summary_mean.csv` (seed averages) and `summary.h5` (groups
/// `/runs` and `/mean`) into the sweep's output directory; returns the paths written.
pub fn write_summary(plan: &Plan, s: &Summary) -> Result<Vec<PathBuf>, SweepError> {
    std::fs::create_dir_all(&plan.out_dir).map_err(|e| {
        SweepError(format!(
            "{}: cannot create directory: {e}",
            plan.out_dir.display()
        ))
    })?;
    let csv_runs = plan.out_dir.join("summary.csv");
    let csv_mean = plan.out_dir.join("summary_mean.csv");
    let h5 = plan.out_dir.join("summary.h5");
    // One writer of the tables at a time (two `--summary` at once would share the temporary
    // names); each table written to a temporary name and renamed, like runs.
    let _lock =
        crate::io::publish::OutputLock::acquire(&h5).map_err(|e| SweepError(e.to_string()))?;
    let write = |path: &Path, text: String| {
        crate::io::publish::write_whole(path, text.as_bytes()).map_err(SweepError)
    };
    write(&csv_runs, tables::csv(&s.runs))?;
    write(&csv_mean, tables::csv(&s.means))?;
    let tmp = crate::io::publish::part_path(&h5);
    // Points still missing are named in both tables' descriptions, and in summary_missing.txt
    // beside the CSVs (removed once every point is complete).
    let total = plan.points.len();
    let missing_names: Vec<&str> = s
        .missing
        .iter()
        .map(|&i| plan.points[i].name.as_str())
        .collect();
    let completeness = if missing_names.is_empty() {
        format!("all {total} points complete")
    } else {
        format!(
            "INCOMPLETE: {} of {total} points missing: {}",
            missing_names.len(),
            missing_names.join(" ")
        )
    };
    let missing_txt = plan.out_dir.join("summary_missing.txt");
    if missing_names.is_empty() {
        let _ = std::fs::remove_file(&missing_txt);
    } else {
        write(&missing_txt, format!("{completeness}\n"))?;
    }
    let runs_desc = format!(
        "one row per completed run of the sweep; <q>_std is the fluctuation of q over the measured samples; {completeness}"
    );
    let mean_desc = format!(
        "runs averaged over run.seed; <col>_se = standard error of the mean over the seeds; {completeness}"
    );
    tables::write_h5_tables(
        &tmp,
        &[
            ("runs", &runs_desc, &s.runs),
            ("mean", &mean_desc, &s.means),
        ],
    )
    .map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        SweepError(e)
    })?;
    crate::io::publish::publish(&tmp, &h5).map_err(SweepError)?;
    Ok(vec![csv_runs, csv_mean, h5])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(text: &str) -> Result<Plan, SweepError> {
        let dir = tempfile::tempdir().unwrap();
        let cfg = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let p = dir.path().join("s.toml");
        std::fs::write(
            &p,
            format!(
                "base = {:?}\n{text}",
                cfg.join("quick.toml").display().to_string()
            ),
        )
        .unwrap();
        Plan::load(&p, Some(&dir.path().join("o")))
    }

    #[test]
    fn odometer_order_sorted_keys_last_fastest() {
        let p = plan("[grid]\n\"run.seed\" = [1, 2]\n\"drive.amplitude\" = [0.01, 0.02, 0.03]\n")
            .unwrap();
        let names: Vec<&str> = p.points.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "amplitude0.01_seed1",
                "amplitude0.01_seed2",
                "amplitude0.02_seed1",
                "amplitude0.02_seed2",
                "amplitude0.03_seed1",
                "amplitude0.03_seed2"
            ]
        );
        assert_eq!(p.points[3].scene.drive.amplitude, 0.02);
        assert_eq!(p.points[3].scene.run.seed, 2);
        assert!(p.points[3].path().ends_with("o/amplitude0.02_seed2.h5"));
    }

    #[test]
    fn points_blocks_and_fixed_overrides() {
        let p = plan(
            "[grid]\n\"run.seed\" = [5]\nrun.measure_cycles = 3\n\
             [[points]]\ndrive.frequency = 20\ndrive.amplitude = [0.05, 0.1]\n\
             [[points]]\ndrive.frequency = 100.0\ndrive.amplitude = 0.01\n",
        )
        .unwrap();
        let names: Vec<&str> = p.points.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "amplitude0.05_frequency20",
                "amplitude0.1_frequency20",
                "amplitude0.01_frequency100"
            ]
        );
        assert!(p.points.iter().all(|q| q.scene.run.seed == 5));
        assert!(p.points.iter().all(|q| q.scene.run.measure_cycles == 3));
        assert_eq!(p.swept, ["drive.amplitude", "drive.frequency"]);
    }

    #[test]
    fn a_bad_point_is_named_before_anything_runs() {
        let e = plan("[grid]\ndrive.amplitude = [0.01, -0.02]\n").unwrap_err();
        let m = e.to_string();
        assert!(m.contains("point 1 (amplitude-0.02)"), "{m}");
        assert!(m.contains("drive.amplitude = -0.02"), "{m}");
        assert!(!m.contains('\n'));
        let e = plan("[grid]\ndrive.amplitud = [0.01]\n").unwrap_err();
        assert!(e.to_string().contains("drive.amplitud"), "{e}");
        let e = plan("[grid]\nrun.seed = []\n").unwrap_err();
        assert!(e.to_string().contains("empty list"), "{e}");
        let e = plan("[grid]\noutput.path = [\"a\", \"b\"]\n").unwrap_err();
        assert!(e.to_string().contains("output.path"), "{e}");
        let e = plan("gird = 1\n").unwrap_err();
        assert!(e.to_string().contains("gird"), "{e}");
        let e = plan("[grid]\nrun.seed=[1]\n[[points]]\nrun.seed = 2\n").unwrap_err();
        assert!(e.to_string().contains("both"), "{e}");
    }

    #[test]
    fn shards_cover_every_point_exactly_once_in_both_slurm_conventions() {
        for points in [1usize, 7, 12, 13] {
            for n in 1..=9 {
                // --array=0-(n-1) and --array=1-n.
                for ids in [(0..n).collect::<Vec<_>>(), (1..=n).collect()] {
                    let mut hits = vec![0; points];
                    for id in ids {
                        let s: Shard = format!("{id}/{n}").parse().unwrap();
                        for (k, h) in hits.iter_mut().enumerate() {
                            if s.contains(k) {
                                *h += 1;
                            }
                        }
                    }
                    assert!(hits.iter().all(|&h| h == 1), "{points} points, {n} shards");
                }
            }
        }
        assert!("3/2".parse::<Shard>().is_err());
        assert!("0/0".parse::<Shard>().is_err());
        assert!("a/2".parse::<Shard>().is_err());
    }

    #[test]
    fn standard_error_of_known_values() {
        let (m, se) = mean_and_standard_error(&[1.0, 2.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((se - (1.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert!(mean_and_standard_error(&[4.0]).1.is_nan());
    }
}
