//! Fuzzing parse + validate (`Scene::from_toml`, `Scene::load`) with a fixed case budget and a
//! fixed seed, so CI runs exactly the same 110,000 cases every time.
//!
//! Inputs: (a) the shipped configs mutated line by line (deleted, duplicated, values swapped or
//! replaced by hostile ones: NaN/inf, huge and tiny numbers, integer overflow, wrong types,
//! unicode, deep nesting, very long strings, random characters, truncation); (b) `--set` pairs on
//! quick.toml (schema keys with random or scaled values, malformed and random keys).
//!
//! Properties, for every case: no panic; no hang (each case is timed, and a watchdog aborts the
//! process naming the input if one runs 20 s); a rejection is one line starting with its origin,
//! naming its key whenever it has one; an accepted scene satisfies the validation's own promises
//! (finite values, step below the stability limit, memory below the machine's, radius mass,
//! stroke below the box) and its stored effective TOML validates to the same scene.
//!
//! Beside the fuzzing, the exact messages for each family of wrongly shaped input (a value where
//! a table belongs, a table where a value belongs, unknown keys and tables, a `--set` table value
//! that replaces a table of the file), from `--set` and from the file, and their exit code 2.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use grainbox::scene::config::{schema_keys, ConfigError, Origin, Scene};
use grainbox::scene::preflight::{machine_memory, MemoryEstimate, MIN_RADIUS_MASS};
use proptest::prelude::*;
use proptest::sample::{select, Index};
use proptest::test_runner::{RngAlgorithm, TestCaseError, TestRng, TestRunner};

mod common;

const QUICK: &str = include_str!("../configs/quick.toml");
const PAPER: &str = include_str!("../configs/lee_A0.01_f100.toml");

/// Cases of the mutated-file target.
const FILE_CASES: u32 = 60_000;
/// Cases of the `--set` target.
const SET_CASES: u32 = 50_000;
/// A case slower than this fails the property (validation is microseconds; a hang is not).
const CASE_BUDGET: Duration = Duration::from_secs(2);
/// A case still running after this long aborts the process, printing the input.
const WATCHDOG: Duration = Duration::from_secs(20);

/// The deterministic runner: fixed seed, no persistence files, bounded shrinking.
fn runner(cases: u32, seed: u8) -> TestRunner {
    let mut config = ProptestConfig::with_cases(cases);
    config.failure_persistence = None;
    config.max_shrink_iters = 2_000;
    config.max_shrink_time = 60_000;
    TestRunner::new_with_rng(
        config,
        TestRng::from_seed(RngAlgorithm::XorShift, &[seed; 16]),
    )
}

/// Aborts the process when one case runs longer than [`WATCHDOG`]: `catch_unwind` cannot stop a
/// loop, so a hang must not be left to CI's global timeout.
struct Watchdog {
    current: Arc<Mutex<Option<(Instant, String)>>>,
    done: Arc<AtomicBool>,
}

impl Watchdog {
    fn start(name: &'static str) -> Watchdog {
        let current: Arc<Mutex<Option<(Instant, String)>>> = Arc::new(Mutex::new(None));
        let done = Arc::new(AtomicBool::new(false));
        let (c, d) = (current.clone(), done.clone());
        std::thread::spawn(move || {
            while !d.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(200));
                if let Some((t, input)) = c.lock().unwrap().as_ref() {
                    if t.elapsed() > WATCHDOG {
                        let shown: String = input.chars().take(2000).collect();
                        eprintln!("{name}: a case ran {WATCHDOG:?}: hang on input:\n{shown}");
                        std::process::abort();
                    }
                }
            }
        });
        Watchdog { current, done }
    }

    /// Time `f` on `input`, under the watchdog.
    fn case<T>(&self, input: String, f: impl FnOnce() -> T) -> (T, Duration) {
        *self.current.lock().unwrap() = Some((Instant::now(), input));
        let t = Instant::now();
        let out = f();
        let took = t.elapsed();
        *self.current.lock().unwrap() = None;
        (out, took)
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        self.done.store(true, Ordering::Relaxed);
    }
}

/// Hostile TOML values (as TOML text; some are not valid TOML at all).
fn hostile_value() -> impl Strategy<Value = String> {
    prop_oneof![
        8 => select(vec![
            "nan", "+nan", "-nan", "inf", "+inf", "-inf", "1e308", "-1e308", "1.8e308", "1e400",
            "1e-320", "5e-324", "0", "0.0", "-0.0", "-1", "1", "2", "9223372036854775807",
            "-9223372036854775808", "99999999999999999999", "0x7fffffffffffffff", "0b1", "0o7",
            "1_000", "\"str\"", "''", "\"\"", "true", "false", "[]", "[1, 2]", "[[1], [2]]",
            "{}", "{ a = 1 }", "1979-05-27T07:32:00Z", "\"ünïcödé ∂ 😀\"", "'\\n'", "\"\\u0000\"",
            "\"gear5\"", "\"verlet\"", "\"GEAR5\"", "4294967295", "4294967296", "1000000000",
            "18446744073709551615", "1e-300", "1e300",
        ])
        .prop_map(String::from),
        3 => any::<f64>().prop_map(toml_float),
        2 => any::<i64>().prop_map(|i| i.to_string()),
        1 => (0usize..200_000).prop_map(|n| format!("\"{}\"", "x".repeat(n))),
        1 => (1usize..300).prop_map(|n| format!("{}1{}", "[".repeat(n), "]".repeat(n))),
        1 => (1usize..300).prop_map(|n| format!("{}1{}", "{ a = ".repeat(n), " }".repeat(n))),
        2 => proptest::collection::vec(any::<char>(), 0..40).prop_map(|c| c.into_iter().collect()),
    ]
}

/// A float as a TOML literal (TOML spells the specials `nan` and `inf`).
fn toml_float(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{x:e}")
    }
}

/// One edit of a config's lines.
#[derive(Debug, Clone)]
enum Edit {
    Delete(Index),
    Duplicate(Index),
    SwapValues(Index, Index),
    SetValue(Index, String),
    Scale(Index, i32),
    Insert(Index, String),
    Truncate(Index),
    ReplaceChar(Index, Index, char),
}

fn inserted_line() -> impl Strategy<Value = String> {
    let key = prop_oneof![
        select(schema_keys().collect::<Vec<_>>()).prop_map(String::from),
        select(schema_keys().collect::<Vec<_>>()).prop_map(|k| k
            .rsplit('.')
            .next()
            .unwrap()
            .to_string()),
        select(vec![
            "\"ключ\"",
            "\"\"",
            "'a.b'",
            "a.b.c.d.e",
            "x",
            "count",
            "🦀"
        ])
        .prop_map(String::from),
        (1usize..200).prop_map(|n| vec!["a"; n].join(".")),
    ];
    prop_oneof![
        4 => (key, hostile_value()).prop_map(|(k, v)| format!("{k} = {v}")),
        2 => select(vec![
            "[particles]", "[particles.radius]", "[run]", "[[run]]", "[contact", "[]", "[a.b.c.d]",
            "[box]\nwidth = 1.0", "particles = 3", "[drive.amplitude]", "\u{feff}[run]", "=",
            "[output]\npath = \"\"",
        ])
        .prop_map(String::from),
        2 => proptest::collection::vec(any::<char>(), 0..80).prop_map(|c| c.into_iter().collect()),
        1 => (1usize..5_000).prop_map(|n| format!("[{}]", vec!["t"; n].join("."))),
    ]
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        3 => any::<Index>().prop_map(Edit::Delete),
        2 => any::<Index>().prop_map(Edit::Duplicate),
        2 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| Edit::SwapValues(a, b)),
        4 => (any::<Index>(), hostile_value()).prop_map(|(i, v)| Edit::SetValue(i, v)),
        3 => (any::<Index>(), -40i32..40).prop_map(|(i, k)| Edit::Scale(i, k)),
        3 => (any::<Index>(), inserted_line()).prop_map(|(i, l)| Edit::Insert(i, l)),
        1 => any::<Index>().prop_map(Edit::Truncate),
        2 => (any::<Index>(), any::<Index>(), any::<char>())
            .prop_map(|(i, j, c)| Edit::ReplaceChar(i, j, c)),
    ]
}

/// `key = value` split of a line (comments dropped), if it is one.
fn split_kv(line: &str) -> Option<(&str, &str)> {
    let (k, v) = line.split_once('=')?;
    let v = v.split('#').next().unwrap_or("").trim();
    Some((k.trim_end(), v))
}

fn apply(text: &str, edits: &[Edit]) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    for e in edits {
        if lines.is_empty() {
            lines.push(String::new());
        }
        let n = lines.len();
        match e {
            Edit::Delete(i) => {
                lines.remove(i.index(n));
            }
            Edit::Duplicate(i) => {
                let l = lines[i.index(n)].clone();
                lines.insert(i.index(n), l);
            }
            Edit::SwapValues(a, b) => {
                let (a, b) = (a.index(n), b.index(n));
                if let (Some((ka, va)), Some((kb, vb))) = (split_kv(&lines[a]), split_kv(&lines[b]))
                {
                    let (la, lb) = (format!("{ka} = {vb}"), format!("{kb} = {va}"));
                    lines[a] = la;
                    lines[b] = lb;
                }
            }
            Edit::SetValue(i, v) => {
                let i = i.index(n);
                if let Some((k, _)) = split_kv(&lines[i]) {
                    lines[i] = format!("{k} = {v}");
                }
            }
            Edit::Scale(i, p) => {
                // Multiply a number by 10^p: sweeps every range check and cross check.
                let i = i.index(n);
                if let Some((k, v)) = split_kv(&lines[i]) {
                    if let Ok(x) = v.parse::<f64>() {
                        let y = x * 10f64.powi(*p);
                        let is_int = !v.contains(['.', 'e', 'E']);
                        lines[i] = if is_int && y.abs() < 9e18 && y.fract() == 0.0 {
                            format!("{k} = {}", y as i64)
                        } else {
                            format!("{k} = {}", toml_float(y))
                        };
                    }
                }
            }
            Edit::Insert(i, l) => lines.insert(i.index(n + 1), l.clone()),
            Edit::Truncate(i) => {
                let all = lines.join("\n");
                let cut: String = all.chars().take(i.index(all.chars().count() + 1)).collect();
                lines = cut.lines().map(String::from).collect();
            }
            Edit::ReplaceChar(i, j, c) => {
                let i = i.index(n);
                let mut chars: Vec<char> = lines[i].chars().collect();
                if !chars.is_empty() {
                    let j = j.index(chars.len());
                    chars[j] = *c;
                    lines[i] = chars.into_iter().collect();
                }
            }
        }
    }
    lines.join("\n")
}

/// The properties every outcome must have. `origin` is how the message must begin.
fn check_outcome(
    result: std::thread::Result<Result<Scene, ConfigError>>,
    took: Duration,
    origin: &str,
) -> Result<(), TestCaseError> {
    let outcome = match result {
        Ok(o) => o,
        Err(p) => {
            let what = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            return Err(TestCaseError::fail(format!("panicked: {what}")));
        }
    };
    prop_assert!(took < CASE_BUDGET, "took {took:?}");
    match outcome {
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(!msg.contains(['\n', '\r']), "not one line: {msg:?}");
            // A key left out and taken from the defaults is named as `default`.
            prop_assert!(
                msg.starts_with(&format!("{origin}: ")) || msg.starts_with("default: "),
                "origin: {msg}"
            );
            prop_assert!(!e.reason.is_empty(), "no reason: {msg}");
            if !e.key.is_empty() && !e.key.chars().any(char::is_control) {
                prop_assert!(msg.contains(&e.key), "key not named: {msg}");
            }
            prop_assert!(
                msg.chars().count() < 2_000,
                "message of {} chars",
                msg.len()
            );
        }
        Ok(s) => check_scene(&s)?,
    }
    Ok(())
}

/// What validation promises about an accepted scene, checked independently of its code path.
fn check_scene(s: &Scene) -> Result<(), TestCaseError> {
    let p = &s.particles;
    let floats = [
        p.density,
        p.radius.mean,
        p.radius.std,
        p.radius.min,
        p.radius.max,
        s.contact.k_n,
        s.contact.k_s,
        s.contact.gamma_n,
        s.contact.mu,
        s.geometry.width,
        s.geometry.height,
        s.geometry.gravity,
        s.drive.amplitude,
        s.drive.frequency,
        s.run.dt,
        s.run.skin,
        s.run.max_overlap,
    ];
    prop_assert!(floats.iter().all(|x| x.is_finite()), "{floats:?}");
    prop_assert!(p.count >= 1 && p.radius.min <= p.radius.max);
    prop_assert!(p.radius.mass_inside() >= MIN_RADIUS_MASS);
    let lim = s.dt_limit();
    prop_assert!(s.run.dt <= lim.dt_max, "dt {} > {:?}", s.run.dt, lim);
    prop_assert!(2.0 * s.drive.amplitude < s.geometry.height);
    let mem = MemoryEstimate::of(p.count, &p.radius, s.run.skin, &s.output, &s.run);
    if let Some((limit, _)) = machine_memory() {
        prop_assert!(mem.total() <= limit);
    }
    // The provenance stored in the output reproduces the scene.
    let again = Scene::from_toml(&s.effective_toml, Origin::Default, &[])
        .map_err(|e| TestCaseError::fail(format!("effective TOML refused: {e}")))?;
    prop_assert!(again == *s, "effective TOML gives another scene");
    Ok(())
}

#[test]
fn fuzz_mutated_config_files() {
    let dog = Watchdog::start("fuzz_mutated_config_files");
    let strategy = (any::<bool>(), proptest::collection::vec(edit(), 1..5));
    let start = Instant::now();
    let (rejected, accepted) = (AtomicU32::new(0), AtomicU32::new(0));
    runner(FILE_CASES, 4)
        .run(&strategy, |(paper, edits)| {
            let base = if paper { PAPER } else { QUICK };
            let text = apply(base, &edits);
            let (result, took) = dog.case(text.clone(), || {
                catch_unwind(AssertUnwindSafe(|| {
                    Scene::from_toml(&text, Origin::File("fuzz.toml".into()), &[])
                }))
            });
            match &result {
                Ok(Err(_)) => rejected.fetch_add(1, Ordering::Relaxed),
                Ok(Ok(_)) => accepted.fetch_add(1, Ordering::Relaxed),
                _ => 0,
            };
            check_outcome(result, took, "fuzz.toml")
        })
        .unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "{FILE_CASES} mutated files in {:.1} s: {} rejected, {} accepted",
        start.elapsed().as_secs_f64(),
        rejected.load(Ordering::Relaxed),
        accepted.load(Ordering::Relaxed)
    );
    // The mutations must reach both outcomes, or the target tests nothing.
    let (rejected, accepted) = (rejected.into_inner(), accepted.into_inner());
    assert!(rejected > FILE_CASES / 4 && accepted > FILE_CASES / 20);
}

/// A `--set` key: mostly schema keys, else near misses and junk.
fn set_key() -> impl Strategy<Value = String> {
    let keys: Vec<&'static str> = schema_keys().collect();
    prop_oneof![
        8 => select(keys.clone()).prop_map(String::from),
        1 => (select(keys.clone()), select(vec![".x", "x", ".", "..", " ", ".a.b.c"]))
            .prop_map(|(k, s)| format!("{k}{s}")),
        1 => select(keys).prop_map(|k| k.split('.').next().unwrap().to_string()),
        1 => proptest::collection::vec(
            select(vec!["particles", "radius", "run", "x", "", " ", "ü", "a.b", "\n"]),
            1..6
        )
        .prop_map(|p| p.join(".")),
        1 => proptest::collection::vec(any::<char>(), 0..30).prop_map(|c| c.into_iter().collect()),
    ]
}

/// A `--set` value: hostile ones, or a plausible number scaled by 10^k.
fn set_value() -> impl Strategy<Value = String> {
    prop_oneof![
        3 => hostile_value(),
        3 => (select(vec![1.0, 0.1, 0.05, 0.15, 0.02, 5e-6, 1e5, 200.0, 0.2, 981.0, 100.0, 0.01]),
              -30i32..30)
            .prop_map(|(x, k)| toml_float(x * 10f64.powi(k))),
        1 => (0i64..100_000_000_000).prop_map(|i| i.to_string()),
        1 => proptest::collection::vec(any::<char>(), 0..20).prop_map(|c| c.into_iter().collect()),
    ]
}

/// The schema's keys whose values are strings.
const STRING_KEYS: [&str; 4] = [
    "output.path",
    "run.integrator",
    "particles.initial",
    "output.final_state",
];

#[test]
fn fuzz_set_overrides() {
    let dog = Watchdog::start("fuzz_set_overrides");
    let pair = prop_oneof![
        9 => (set_key(), set_value()).prop_map(|(k, v)| format!("{k}={v}")),
        1 => proptest::collection::vec(any::<char>(), 0..30).prop_map(|c| c.into_iter().collect()),
    ];
    let strategy = proptest::collection::vec(pair, 1..5);
    let start = Instant::now();
    let (rejected, accepted) = (AtomicU32::new(0), AtomicU32::new(0));
    runner(SET_CASES, 7)
        .run(&strategy, |sets: Vec<String>| {
            let (result, took) = dog.case(sets.join(" --set "), || {
                catch_unwind(AssertUnwindSafe(|| {
                    Scene::from_toml(QUICK, Origin::File("quick.toml".into()), &sets)
                }))
            });
            // A string where a number, integer or boolean belongs is refused by that very key
            // (types are checked before any range or cross check).
            let single_string = sets.len() == 1
                && sets[0].split_once('=').is_some_and(|(k, v)| {
                    v == "\"str\"" && schema_keys().any(|s| s == k) && !STRING_KEYS.contains(&k)
                });
            if single_string {
                if let Ok(Err(e)) = &result {
                    prop_assert_eq!(&e.key, sets[0].split_once('=').unwrap().0);
                } else {
                    return Err(TestCaseError::fail("a wrongly typed value was accepted"));
                }
            }
            match &result {
                Ok(Err(_)) => rejected.fetch_add(1, Ordering::Relaxed),
                Ok(Ok(_)) => accepted.fetch_add(1, Ordering::Relaxed),
                _ => 0,
            };
            // quick.toml names its file; an error from a `--set` names `--set`.
            let origin = match &result {
                Ok(Err(e)) if e.origin == Origin::Set => "--set",
                Ok(Err(e)) if e.origin == Origin::Default => "default",
                _ => "quick.toml",
            };
            check_outcome(result, took, origin)
        })
        .unwrap_or_else(|e| panic!("{e}"));
    let (rejected, accepted) = (rejected.into_inner(), accepted.into_inner());
    eprintln!(
        "{SET_CASES} --set cases in {:.1} s: {rejected} rejected, {accepted} accepted",
        start.elapsed().as_secs_f64()
    );
    assert!(rejected > SET_CASES / 4 && accepted > SET_CASES / 50);
}

/// `Scene::load` on files that are not text, not there, or not files.
#[test]
fn load_hostile_paths() {
    let dir = tempfile::tempdir().unwrap();
    let binary = dir.path().join("binary.toml");
    std::fs::write(&binary, [0xff, 0xfe, 0x00, 0x80, b'\n', 0xc3]).unwrap();
    let bom = dir.path().join("bom.toml");
    std::fs::write(&bom, format!("\u{feff}{QUICK}")).unwrap();
    let missing = dir.path().join("missing.toml");
    for path in [
        binary.as_path(),
        missing.as_path(),
        dir.path(),
        Path::new(""),
    ] {
        let e = Scene::load(path, &[]).unwrap_err();
        let msg = e.to_string();
        assert!(!msg.contains('\n') && msg.contains("cannot read"), "{msg}");
    }
    // A byte-order mark is either accepted or refused in one line, never a panic.
    if let Err(e) = Scene::load(&bom, &[]) {
        assert!(!e.to_string().contains('\n'), "{e}");
    }
}

// ---- wrongly shaped input: the exact messages ---------------------------------------------

/// The `--set` error on quick.toml.
fn set_error(sets: &[&str]) -> ConfigError {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    match Scene::from_toml(QUICK, Origin::File("quick.toml".into()), &sets) {
        Err(e) => e,
        Ok(_) => panic!("{sets:?} accepted"),
    }
}

/// quick.toml's sections without `[box]` and without `[particles.radius]` (for files that give
/// them another shape).
fn quick_without(section: &str) -> String {
    let mut out = Vec::new();
    let mut skipping = false;
    for line in QUICK.lines() {
        if line.starts_with('[') {
            skipping = line.split_whitespace().next() == Some(section);
        }
        if !skipping {
            out.push(line);
        }
    }
    let text = out.join("\n");
    assert!(!text.contains(section), "{section} still in quick.toml");
    text
}

/// One line: `ORIGIN: KEY = VALUE: REASON`, with every part as asserted.
fn assert_message(e: &ConfigError, origin: &str, key: &str, value: &str, reason: &str) {
    let msg = e.to_string();
    assert!(!msg.contains('\n'), "{msg}");
    assert_eq!(e.key, key, "{msg}");
    assert_eq!(e.value, value, "{msg}");
    assert!(e.reason.starts_with(reason), "reason: {msg}");
    assert!(
        msg.starts_with(&format!("{origin}: {key} = {value}: {reason}")),
        "{msg}"
    );
}

/// A value (scalar or array) where a section or sub-table belongs is refused by the table's key
/// as `expected a table`, listing its keys (sub-tables included), from `--set` and from the file.
#[test]
fn a_value_for_a_table_is_refused_as_expected_a_table() {
    for (set, key, value, reason) in [
        ("box=3", "box", "3", "expected a table (keys width, height, gravity, sidewalls, sidewalls_move)"),
        ("particles=3", "particles", "3", "expected a table (keys count, density, radius, initial, species)"),
        ("particles.radius=3", "particles.radius", "3", "expected a table (keys mean, std, min, max)"),
        ("particles.radius=[1]", "particles.radius", "[1]", "expected a table (keys mean, std, min, max)"),
        (
            "contact=1",
            "contact",
            "1",
            "expected a table (keys law, k_n, k_s, gamma_n, mu, shear_truncation, onset_correction, restitution, wall)",
        ),
        (
            "drive=true",
            "drive",
            "true",
            "expected a table (keys amplitude, frequency, phase, waveform, harmonics, tap_every)",
        ),
        ("run=\"x\"", "run", "\"x\"", "expected a table (keys dt, tolerance, seed, relax_steps, warmup_cycles, measure_cycles, samples_per_cycle, skin, integrator, max_overlap, checkpoint_every, checkpoint_minutes)"),
        ("output=[1]", "output", "[1]", "expected a table (keys path, y_bins, phase_bins, x_bins, y_max, final_state, snapshot_every, snapshot_from, snapshot_cycles)"),
        ("theory=1.5", "theory", "1.5", "expected a table (keys t, q, r, gamma, e_w, a)"),
    ] {
        let e = set_error(&[set]);
        assert_eq!(e.origin, Origin::Set, "{e}");
        assert_message(&e, "--set", key, value, reason);
        assert_eq!(e.reason, reason, "{e}");
    }
    // From the file: a section and a sub-table written as values.
    let file = Origin::File("shape.toml".into());
    let text = format!("box = 3\n{}", quick_without("[box]"));
    let e = Scene::from_toml(&text, file.clone(), &[]).unwrap_err();
    assert_message(
        &e,
        "shape.toml",
        "box",
        "3",
        "expected a table (keys width, height, gravity, sidewalls, sidewalls_move)",
    );
    let text =
        quick_without("[particles.radius]").replace("density = 0.1", "density = 0.1\nradius = 3");
    let e = Scene::from_toml(&text, file.clone(), &[]).unwrap_err();
    assert_message(
        &e,
        "shape.toml",
        "particles.radius",
        "3",
        "expected a table (keys mean, std, min, max)",
    );
    // The file's `box = 3` is the file's mistake even when a `--set` reaches below it.
    let text = format!("box = 3\n{}", quick_without("[box]"));
    let e = Scene::from_toml(&text, file, &["box.width=2".to_string()]).unwrap_err();
    assert_message(
        &e,
        "shape.toml",
        "box",
        "3",
        "expected a table (keys width, height, gravity, sidewalls, sidewalls_move)",
    );
}

/// A table where a value belongs is refused by the value's key, `expected <its type>, not a
/// table`; a `--set` below a value names the value's key and type.
#[test]
fn a_table_for_a_value_is_refused_by_its_key_and_type() {
    for (set, key, value, reason) in [
        (
            "contact.k_n={}",
            "contact.k_n",
            "{}",
            "expected a number, not a table",
        ),
        (
            "particles.count={a=1}",
            "particles.count",
            "{ a = 1 }",
            "expected an integer, not a table",
        ),
        (
            "particles.radius.mean={a=1}",
            "particles.radius.mean",
            "{ a = 1 }",
            "expected a number, not a table",
        ),
        (
            "contact.shear_truncation={}",
            "contact.shear_truncation",
            "{}",
            "expected true or false, not a table",
        ),
        (
            "output.path={}",
            "output.path",
            "{}",
            "expected a string, not a table",
        ),
        (
            "run.integrator={}",
            "run.integrator",
            "{}",
            "expected a string, not a table",
        ),
        (
            "theory.a={b=1}",
            "theory.a",
            "{ b = 1 }",
            "expected a number, not a table",
        ),
        (
            "box.width.x=1",
            "box.width.x",
            "1",
            "box.width takes a number, not a table",
        ),
        (
            "particles.radius.mean.x=1",
            "particles.radius.mean.x",
            "1",
            "particles.radius.mean takes a number, not a table",
        ),
        (
            "run.seed.a.b=1",
            "run.seed.a.b",
            "1",
            "run.seed takes an integer, not a table",
        ),
    ] {
        let e = set_error(&[set]);
        assert_eq!(e.origin, Origin::Set, "{e}");
        assert_message(&e, "--set", key, value, reason);
        assert_eq!(e.reason, reason, "{e}");
    }
    // Inside a `--set` table value: still `--set`, named by the inner key.
    let e = set_error(&["particles.radius={mean=\"x\",std=0.02,min=0.05,max=0.15}"]);
    assert_message(
        &e,
        "--set",
        "particles.radius.mean",
        "\"x\"",
        "expected a number",
    );
    // From the file.
    let text = QUICK.replace("k_n = 1.0e5", "k_n = { a = 1 }");
    let e = Scene::from_toml(&text, Origin::File("shape.toml".into()), &[]).unwrap_err();
    assert_message(
        &e,
        "shape.toml",
        "contact.k_n",
        "{ a = 1 }",
        "expected a number, not a table",
    );
}

/// An unknown key is refused by its first leaf, with the keys known where it is (sub-tables
/// listed and marked); an unknown table inside a section, and an unknown section, say so.
#[test]
fn unknown_keys_name_the_known_keys_and_tables_there() {
    let sections = "(the sections are particles, contact, box, drive, run, output, theory)";
    let particles =
        "known keys here: particles.count, particles.density, particles.radius (a table), particles.initial, particles.species (tables)";
    for (set, key, value, reason) in [
        ("particles.colour=1", "particles.colour", "1", format!("unknown key; {particles}")),
        (
            "particles.radius.colour=1",
            "particles.radius.colour",
            "1",
            "unknown key; known keys here: particles.radius.mean, particles.radius.std, \
             particles.radius.min, particles.radius.max"
                .to_string(),
        ),
        ("particles.foo={}", "particles.foo", "{}", format!("unknown key; {particles}")),
        (
            "particles.foo.bar=1",
            "particles.foo.bar",
            "1",
            format!("unknown key: particles has no table `foo`; {particles}"),
        ),
        (
            "box.x.y=1",
            "box.x.y",
            "1",
            "unknown key: box has no table `x`; known keys here: box.width, box.height, box.gravity, box.sidewalls, box.sidewalls_move"
                .to_string(),
        ),
        ("nosuch=1", "nosuch", "1", format!("unknown key: no section `nosuch` {sections}")),
        ("nosuch={}", "nosuch", "{}", format!("unknown key: no section `nosuch` {sections}")),
        ("nosuch.a.b=1", "nosuch.a.b", "1", format!("unknown key: no section `nosuch` {sections}")),
        ("theory.b=1", "theory.b", "1", "unknown key; known keys here: theory.t, theory.q, theory.r, theory.gamma, theory.e_w, theory.a".to_string()),
    ] {
        let e = set_error(&[set]);
        assert_eq!(e.origin, Origin::Set, "{e}");
        assert_message(&e, "--set", key, value, &reason);
        assert_eq!(e.reason, reason, "{e}");
    }
    // From the file: the first leaf names the unknown table.
    let file = Origin::File("shape.toml".into());
    let e = Scene::from_toml(
        &format!("{QUICK}\n[particles.foo]\nbar = 1\n"),
        file.clone(),
        &[],
    )
    .unwrap_err();
    assert_message(
        &e,
        "shape.toml",
        "particles.foo.bar",
        "1",
        &format!("unknown key: particles has no table `foo`; {particles}"),
    );
    let e = Scene::from_toml(&format!("{QUICK}\n[x]\ny = 1\n"), file, &[]).unwrap_err();
    assert_message(
        &e,
        "shape.toml",
        "x.y",
        "1",
        &format!("unknown key: no section `x` {sections}"),
    );
}

/// A `--set KEY={...}` replaces the whole table: keys of the file it does not repeat are not
/// silently lost. The message names the `--set`, its key and value, and the keys left missing
/// (required) or dropped (defaulted), in schema order; a later `--set` of those keys, or a table
/// value that gives them all, is accepted. A key the file itself lacks stays the file's fault.
#[test]
fn a_table_value_that_drops_keys_is_refused_naming_the_set() {
    let hint = "; to change single keys give their dotted paths, e.g. --set";
    for (sets, key, value, reason) in [
        (
            vec!["particles={count=5}"],
            "particles",
            "{count=5}",
            "replaces the whole table and leaves particles.density, particles.radius.mean, \
             particles.radius.std, particles.radius.min, particles.radius.max missing"
                .to_string(),
        ),
        (
            vec!["contact={}"],
            "contact",
            "{}",
            "replaces the whole table and leaves contact.k_n, contact.k_s, contact.gamma_n, \
             contact.mu missing"
                .to_string(),
        ),
        (
            vec!["particles.radius={mean=0.1}"],
            "particles.radius",
            "{mean=0.1}",
            "replaces the whole table and leaves particles.radius.std, particles.radius.min, \
             particles.radius.max missing"
                .to_string(),
        ),
        (
            vec!["output={path=\"a\"}"],
            "output",
            "{path=\"a\"}",
            "replaces the whole table and drops output.y_bins, output.phase_bins (they would \
             silently take their defaults)"
                .to_string(),
        ),
        // A restitution replaces the damping: γ_n follows from it and is not named.
        (
            vec!["contact={k_n=1e5,k_s=1e5,mu=0.2,restitution=0.9}"],
            "contact",
            "{k_n=1e5,k_s=1e5,mu=0.2,restitution=0.9}",
            "replaces the whole table and drops contact.shear_truncation (they would silently \
             take their defaults)"
                .to_string(),
        ),
        // The sine's amplitude is required (it has no default).
        (
            vec!["drive={frequency=100}"],
            "drive",
            "{frequency=100}",
            "replaces the whole table and leaves drive.amplitude missing".to_string(),
        ),
        // The last table value is the one that dropped the keys.
        (
            vec![
                "particles={count=5,density=0.1,radius={mean=0.1,std=0.02,min=0.05,max=0.15}}",
                "particles={count=6}",
            ],
            "particles",
            "{count=6}",
            "replaces the whole table and leaves particles.density".to_string(),
        ),
    ] {
        let e = set_error(&sets);
        assert_eq!(e.origin, Origin::Set, "{e}");
        assert_message(&e, "--set", key, value, &reason);
        assert!(e.reason.contains(hint) || value == "{}", "{e}");
    }
    assert!(set_error(&["particles={count=5}"])
        .reason
        .ends_with("--set particles.count=5"));
    // Accepted: the table given whole, or the dropped keys set again.
    let ok = |sets: &[&str]| {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Scene::from_toml(QUICK, Origin::File("quick.toml".into()), &sets)
            .unwrap_or_else(|e| panic!("{sets:?}: {e}"))
    };
    let s = ok(&["particles.radius={mean=0.1,std=0.03,min=0.05,max=0.15}"]);
    assert_eq!(s.particles.radius.std, 0.03);
    let s = ok(&[
        "output={path=\"a.h5\"}",
        "output.y_bins=20",
        "output.phase_bins=100",
    ]);
    assert_eq!(
        (s.output.y_bins, s.output.path.to_str()),
        (20, Some("a.h5"))
    );
    assert_eq!(ok(&["theory={t=2}"]).theory.t, 2.0); // quick.toml has no [theory]
                                                     // A table the file lacks, created by a `--set` table value without a required key.
    let no_drive: String = QUICK
        .lines()
        .filter(|l| {
            !(l.starts_with("[drive]") || l.starts_with("amplitude") || l.starts_with("frequency"))
        })
        .collect::<Vec<_>>()
        .join("\n");
    let file = Origin::File("shape.toml".into());
    let e =
        Scene::from_toml(&no_drive, file.clone(), &["drive={amplitude=0.01}".into()]).unwrap_err();
    assert_message(
        &e,
        "--set",
        "drive",
        "{amplitude=0.01}",
        "a table value leaves the required key drive.frequency missing",
    );
    // Without any `--set`, the file's own gap is the file's.
    let e = Scene::from_toml(&no_drive, file.clone(), &[]).unwrap_err();
    assert_message(
        &e,
        "shape.toml",
        "drive.frequency",
        "<missing>",
        "required key is missing",
    );
    // An inline table in the file that lacks a key: the file's.
    let text = quick_without("[particles.radius]")
        .replace("density = 0.1", "density = 0.1\nradius = { mean = 0.1 }");
    let e = Scene::from_toml(&text, file, &[]).unwrap_err();
    assert_message(
        &e,
        "shape.toml",
        "particles.radius.std",
        "<missing>",
        "required key is missing",
    );
}

/// Through the binary: exit 2 and exactly the one line, `grainbox: ` and the message.
#[test]
fn wrongly_shaped_input_exits_2_with_one_line() {
    let quick = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
    let q = quick.display().to_string();
    for (set, line) in [
        (
            "particles={count=5}",
            "--set: particles = {count=5}: replaces the whole table and leaves particles.density, \
             particles.radius.mean, particles.radius.std, particles.radius.min, \
             particles.radius.max missing; to change single keys give their dotted paths, e.g. \
             --set particles.count=5"
                .to_string(),
        ),
        (
            "box=3",
            "--set: box = 3: expected a table (keys width, height, gravity, sidewalls, sidewalls_move)".to_string(),
        ),
        (
            "particles.radius=3",
            "--set: particles.radius = 3: expected a table (keys mean, std, min, max)".to_string(),
        ),
        (
            "contact.k_n={}",
            "--set: contact.k_n = {}: expected a number, not a table".to_string(),
        ),
        (
            "particles.x=1",
            "--set: particles.x = 1: unknown key; known keys here: particles.count, \
             particles.density, particles.radius (a table), particles.initial, particles.species (tables)"
                .to_string(),
        ),
    ] {
        for cmd in ["check", "run"] {
            let o = common::bin()
                .args([cmd, q.as_str(), "--set", set])
                .current_dir(std::env::temp_dir())
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{cmd} --set {set}: {err}");
            assert_eq!(err, format!("grainbox: {line}\n"), "{cmd} --set {set}");
        }
    }
}
