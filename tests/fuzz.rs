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

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use grainbox::config::{
    machine_memory, schema_keys, ConfigError, DtLimit, MemoryEstimate, Origin, Scene,
    MIN_RADIUS_MASS,
};
use proptest::prelude::*;
use proptest::sample::{select, Index};
use proptest::test_runner::{RngAlgorithm, TestCaseError, TestRng, TestRunner};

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
    let lim = DtLimit::of(p.density, &p.radius, &s.contact, s.run.integrator);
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
                    v == "\"str\""
                        && schema_keys().any(|s| s == k)
                        && k != "output.path"
                        && k != "run.integrator"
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
