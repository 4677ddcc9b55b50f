//! Particle snapshots (`output.snapshot_*`, docs/output.md "Snapshots"): the H5MD layout and its
//! frame times, that taking frames changes no bit of the run, the round trip through
//! `output.final_state` and `particles.initial`, frames kept under SIGKILL, `export` read back
//! exactly, films whose pixels show every disk, the packing figure, and the real readers
//! (pyh5md, h5py, OVITO, VTK) through tests/readers/check_readers.py.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use grainbox::io::frames::FrameFile;
use grainbox::run::snapshot::Frame;
use grainbox::scene::initial::State;
use grainbox::study::movie::{Colour, Layout, Scale, SAND};

fn quick() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml")
}

/// 2000 relaxation steps, 1 warm-up and 3 measured cycles of 2000 steps (dt = 5·10⁻⁶ s, f =
/// 100 Hz), a frame every half cycle: 9 frames at steps 2000, 3000, …, 10000.
const SETS: [&str; 6] = [
    "run.relax_steps=2000",
    "run.warmup_cycles=1",
    "run.measure_cycles=3",
    "output.y_bins=10",
    "output.phase_bins=20",
    "output.snapshot_every=0.5",
];

fn grainbox(args: &[&str]) -> Output {
    common::bin().args(args).output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let o = grainbox(args);
    assert!(
        o.status.success(),
        "grainbox {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Run quick.toml with [`SETS`] and `extra` into `out`.
fn run(out: &Path, extra: &[&str]) {
    let mut args = vec![
        "run".to_string(),
        quick().display().to_string(),
        "--quiet".into(),
        "--out".into(),
        out.display().to_string(),
    ];
    for s in SETS.iter().chain(extra) {
        args.push("--set".into());
        args.push(s.to_string());
    }
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    ok(&a);
}

/// One run with snapshots and its final state, shared by the tests of this file.
struct Shared {
    _dir: tempfile::TempDir,
    run: PathBuf,
    last: PathBuf,
}

fn shared() -> &'static Shared {
    static S: OnceLock<Shared> = OnceLock::new();
    S.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let (run_h5, last) = (dir.path().join("bed.h5"), dir.path().join("last.csv"));
        run(
            &run_h5,
            &[&format!(
                "output.final_state={:?}",
                last.display().to_string()
            )],
        );
        Shared {
            _dir: dir,
            run: run_h5,
            last,
        }
    })
}

fn frame_bits(f: &Frame) -> Vec<u64> {
    [&f.x, &f.y, &f.vx, &f.vy, &f.omega]
        .into_iter()
        .flatten()
        .map(|v| v.to_bits())
        .chain([
            f.step,
            f.time.to_bits(),
            f.bottom.to_bits(),
            f.phase.to_bits(),
        ])
        .collect()
}

fn attr_str(obj: &hdf5::Location, name: &str) -> String {
    obj.attr(name)
        .unwrap()
        .read_scalar::<hdf5::types::VarLenUnicode>()
        .unwrap()
        .to_string()
}

/// The H5MD 1.1 layout (h5md, box, time-dependent and fixed elements, observables, units), and
/// the frames where the scene asks for them: steps 2000 + 1000 k and t = k/(2f), each holding
/// the state the series sampled at that time (the centre of mass is /series/y + y_rest there).
#[test]
fn snapshots_follow_h5md_and_are_taken_when_asked() {
    let s = shared();
    let f = hdf5::File::open(&s.run).unwrap();
    let h5md = f.group("h5md").unwrap();
    assert_eq!(
        h5md.attr("version").unwrap().read_raw::<i32>().unwrap(),
        vec![1, 1]
    );
    assert_eq!(
        attr_str(&f.group("h5md/creator").unwrap(), "name"),
        "grainbox"
    );
    assert_eq!(
        attr_str(&f.group("h5md/creator").unwrap(), "version"),
        grainbox::VERSION
    );
    assert!(!attr_str(&f.group("h5md/author").unwrap(), "name").is_empty());
    let bx = f.group("particles/disks/box").unwrap();
    assert_eq!(
        bx.attr("dimension").unwrap().read_scalar::<i32>().unwrap(),
        2
    );
    let edges: Vec<f64> = bx.dataset("edges").unwrap().read_raw().unwrap();
    assert_eq!(
        edges,
        vec![1.0, 1.0e4],
        "W and the plate separation of quick.toml"
    );
    for (name, unit, shape) in [
        ("position/value", "cm", vec![9, 100, 2]),
        ("velocity/value", "cm s-1", vec![9, 100, 2]),
        ("angular_velocity/value", "rad s-1", vec![9, 100]),
        ("position/time", "s", vec![9]),
        ("radius", "cm", vec![100]),
        ("mass", "g", vec![100]),
    ] {
        let ds = f.dataset(&format!("particles/disks/{name}")).unwrap();
        assert_eq!(ds.shape(), shape, "{name}");
        assert_eq!(attr_str(&ds, "unit"), unit, "{name}");
    }
    let step: Vec<i64> = f
        .dataset("particles/disks/position/step")
        .unwrap()
        .read_raw()
        .unwrap();
    assert_eq!(step, (0..9).map(|k| 2000 + 1000 * k).collect::<Vec<i64>>());
    let vstep: Vec<i64> = f
        .dataset("particles/disks/velocity/step")
        .unwrap()
        .read_raw()
        .unwrap();
    assert_eq!(vstep, step, "velocity shares position's steps");
    let time: Vec<f64> = f
        .dataset("particles/disks/position/time")
        .unwrap()
        .read_raw()
        .unwrap();
    for (k, t) in time.iter().enumerate() {
        assert!(
            (t - k as f64 * 0.005).abs() < 1e-12,
            "frame {k} at t = {t} s"
        );
    }
    let bottom: Vec<f64> = f
        .dataset("observables/bottom_plate/value")
        .unwrap()
        .read_raw()
        .unwrap();
    let top: Vec<f64> = f
        .dataset("observables/top_plate/value")
        .unwrap()
        .read_raw()
        .unwrap();
    for (b, t) in bottom.iter().zip(&top) {
        assert!((t - b - 1.0e4).abs() < 1e-9);
        assert!(
            b.abs() <= 0.01 + 1e-15,
            "the plate within the drive amplitude: {b}"
        );
    }

    let frames = FrameFile::open(&s.run).unwrap();
    assert_eq!(frames.len(), 9);
    let series_t: Vec<f64> = f.dataset("series/t").unwrap().read_raw().unwrap();
    let series_y: Vec<f64> = f.dataset("series/y_exp").unwrap().read_raw().unwrap();
    let y_rest = f
        .group("summary")
        .unwrap()
        .attr("y_rest")
        .unwrap()
        .read_scalar::<f64>()
        .unwrap();
    let series_y: Vec<f64> = series_y.iter().map(|y| y + y_rest).collect();
    let rest = frames.frame(0).unwrap().center_of_mass_y(&frames.disks);
    assert!(
        (rest - y_rest).abs() < 1e-12,
        "frame 0 is the relaxed packing: {rest} vs {y_rest}"
    );
    let mut matched = 0;
    for k in 0..frames.len() {
        let fr = frames.frame(k).unwrap();
        assert!(
            fr.x.iter().all(|&x| (0.0..1.0).contains(&x)),
            "x wrapped into [0, W)"
        );
        if let Some(i) = series_t.iter().position(|t| (t - fr.time).abs() < 1e-12) {
            let com = fr.center_of_mass_y(&frames.disks);
            assert!(
                (com - series_y[i]).abs() < 1e-9 * com.abs().max(1.0),
                "frame {k}: centre of mass {com} cm, /series/y {} cm",
                series_y[i]
            );
            matched += 1;
        }
    }
    assert!(matched >= 6, "{matched} frames at sample times");
}

/// The last frame is `output.final_state`, bit for bit, and a run restarted from that file
/// with `particles.initial` starts from exactly that state and continues.
#[test]
fn the_last_frame_is_the_final_state_and_a_run_continues_from_it() {
    let s = shared();
    let frames = FrameFile::open(&s.run).unwrap();
    let last = frames.frame(frames.len() - 1).unwrap();
    let st = State::parse(&std::fs::read_to_string(&s.last).unwrap()).unwrap();
    let col = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(col(&st.x), col(&last.x));
    assert_eq!(col(&st.y), col(&last.y));
    assert_eq!(col(&st.vx), col(&last.vx));
    assert_eq!(col(&st.vy), col(&last.vy));
    assert_eq!(col(&st.omega), col(&last.omega));
    assert_eq!(col(&st.radius), col(&frames.disks.radius));

    let dir = tempfile::tempdir().unwrap();
    let (toml, out) = (dir.path().join("again.toml"), dir.path().join("again.h5"));
    let quick = std::fs::read_to_string(quick()).unwrap();
    // quick.toml's physics with the state file in place of the insertion keys.
    let mut text = String::new();
    let mut skip = false;
    for line in quick.lines() {
        if line.starts_with('[') {
            skip = line.starts_with("[particles.radius]");
        }
        if skip || line.starts_with("count") {
            continue;
        }
        text.push_str(line);
        text.push('\n');
        if line.starts_with("[particles]") {
            text.push_str(&format!("initial = {:?}\n", s.last.display().to_string()));
        }
    }
    std::fs::write(&toml, text).unwrap();
    let t = toml.display().to_string();
    let o = out.display().to_string();
    ok(&[
        "run",
        &t,
        "--quiet",
        "--out",
        &o,
        "--set",
        "run.relax_steps=0",
        "--set",
        "run.warmup_cycles=0",
        "--set",
        "run.measure_cycles=1",
        "--set",
        "output.y_bins=10",
        "--set",
        "output.phase_bins=20",
        "--set",
        "output.snapshot_every=0.5",
    ]);
    let again = FrameFile::open(&out).unwrap();
    assert_eq!(again.len(), 3);
    let first = again.frame(0).unwrap();
    assert_eq!(
        col(&first.x),
        col(&last.x),
        "starts where the first run ended"
    );
    assert_eq!(col(&first.y), col(&last.y));
    assert_eq!(col(&first.vx), col(&last.vx));
    assert_eq!(col(&first.omega), col(&last.omega));
    // It continues: the disks move on, by less than a bed's height in a cycle.
    let next = again.frame(2).unwrap();
    let moved = next
        .y
        .iter()
        .zip(&first.y)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        moved > 0.0 && moved < 2.0,
        "largest move {moved} cm in a cycle"
    );
}

/// Frames move batch boundaries only: the series and fields of a run with snapshots are those
/// of the same run without, bit for bit; without snapshots the file has no /particles.
#[test]
fn snapshots_change_no_bit_of_the_run_and_off_writes_none() {
    let s = shared();
    let dir = tempfile::tempdir().unwrap();
    let off = dir.path().join("off.h5");
    run(&off, &["output.snapshot_every=0"]);
    let groups = ["series", "fields"];
    let (a, b) = (
        common::dataset_bits(&s.run, &groups),
        common::dataset_bits(&off, &groups),
    );
    assert!(!a.is_empty());
    assert!(a == b, "series or fields differ with snapshots on");
    let f = hdf5::File::open(&off).unwrap();
    assert!(f.group("particles").is_err() && f.group("h5md").is_err());
}

/// SIGKILL mid-run: the in-progress file holds whole frames, each the uninterrupted run's frame
/// bit for bit, and every frame up to the cycle before the last checkpoint (frames are flushed
/// with the series, every cycle); `--resume` ends with every frame of the uninterrupted run.
#[test]
fn sigkill_keeps_the_frames_and_resume_restores_them_all() {
    let dir = tempfile::tempdir().unwrap();
    let long = [
        "run.measure_cycles=30",
        "run.checkpoint_every=1",
        "output.snapshot_every=0.25",
    ];
    let want_path = dir.path().join("want.h5");
    run(&want_path, &long);
    let want = FrameFile::open(&want_path).unwrap();
    let want: Vec<Vec<u64>> = (0..want.len())
        .map(|k| frame_bits(&want.frame(k).unwrap()))
        .collect();
    assert_eq!(want.len(), 1 + 31 * 4);

    let out = dir.path().join("killed.h5");
    let mut cmd = common::bin();
    cmd.args(["run", &quick().display().to_string(), "--quiet", "--out"])
        .arg(&out);
    for s in SETS.iter().chain(&long) {
        cmd.args(["--set", s]);
    }
    let sets: Vec<String> = SETS.iter().chain(&long).map(|s| s.to_string()).collect();
    let scene = grainbox::scene::config::Scene::load(&quick(), &sets)
        .unwrap()
        .with_output_path(out.clone());
    let ckpt = grainbox::run::checkpoint::path_for(&out);
    let mut child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait for a checkpoint some cycles into the measurement, then kill.
    let t = Instant::now();
    let at = loop {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before the kill"
        );
        if let Ok((st, _)) = grainbox::run::checkpoint::load(&scene, &ckpt) {
            if st.sim.steps() >= 2000 + 8 * 2000 {
                break st.sim.steps();
            }
        }
        assert!(t.elapsed() < Duration::from_secs(300), "no progress");
        std::thread::sleep(Duration::from_millis(2));
    };
    child.kill().unwrap();
    let _ = child.wait();
    let part = grainbox::io::publish::part_path(&out);
    let got = FrameFile::open(&part).unwrap();
    // Frames are written with the series' block of each cycle and flushed with it: the kill may
    // fall between the checkpoint and that cycle's flush, so one cycle's frames may wait.
    let before = want.iter().filter(|b| b[b.len() - 4] + 2000 <= at).count();
    assert!(
        got.len() >= before && got.len() <= want.len(),
        "{} frames kept, {before} taken by the checkpoint at step {at}",
        got.len()
    );
    for (k, w) in want.iter().enumerate().take(got.len()) {
        assert_eq!(frame_bits(&got.frame(k).unwrap()), *w, "kept frame {k}");
    }
    drop(got);
    let mut resume = common::bin();
    resume
        .args([
            "run",
            &quick().display().to_string(),
            "--quiet",
            "--resume",
            "--out",
        ])
        .arg(&out);
    for s in &sets {
        resume.args(["--set", s]);
    }
    let o = resume.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let done = FrameFile::open(&out).unwrap();
    assert_eq!(done.len(), want.len());
    for (k, w) in want.iter().enumerate() {
        assert_eq!(&frame_bits(&done.frame(k).unwrap()), w, "resumed frame {k}");
    }
}

fn numbers(line: &str) -> Vec<f64> {
    line.split_whitespace()
        .map(|w| w.parse().unwrap())
        .collect()
}

/// `export` writes the chosen frames, numbered by frame, in each format's layout, and every
/// number reads back to the run file's bits (Rust prints the shortest round-trip form).
#[test]
fn export_writes_each_format_and_the_numbers_read_back_exactly() {
    let s = shared();
    let frames = FrameFile::open(&s.run).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let run_s = s.run.display().to_string();
    for (format, ext) in [("xyz", "xyz"), ("lammps-dump", "dump"), ("vtk", "vtk")] {
        let d = dir.path().join(format);
        ok(&[
            "export",
            &run_s,
            "--format",
            format,
            "--out",
            &d.display().to_string(),
            "--frames",
            "1:9:3",
            "--quiet",
        ]);
        let mut names: Vec<String> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(
            names,
            [1, 4, 7].map(|k| format!("bed_{k:05}.{ext}")).to_vec(),
            "{format}"
        );
        for k in [1usize, 4, 7] {
            let fr = frames.frame(k).unwrap();
            let text = std::fs::read_to_string(d.join(format!("bed_{k:05}.{ext}"))).unwrap();
            let lines: Vec<&str> = text.lines().collect();
            let n = fr.len();
            // (x, y, vx, vy, ω, radius) of disk i as the file states them.
            let rows: Vec<[f64; 6]> = match format {
                "xyz" => {
                    assert_eq!(lines[0], "100");
                    assert!(lines[1].contains("Lattice=\"1 0 0 0 10000 0 0 0 1\""));
                    assert!(lines[1].contains("pbc=\"T F F\""));
                    lines[2..2 + n]
                        .iter()
                        .map(|l| {
                            let v = numbers(l);
                            [v[2], v[3], v[5], v[6], v[8], v[1]]
                        })
                        .collect()
                }
                "lammps-dump" => {
                    let at = lines
                        .iter()
                        .position(|l| l.starts_with("ITEM: ATOMS"))
                        .unwrap();
                    assert_eq!(lines[at], "ITEM: ATOMS id radius x y vx vy omegaz");
                    assert_eq!(lines[at - 4], "ITEM: BOX BOUNDS pp ff pp");
                    lines[at + 1..at + 1 + n]
                        .iter()
                        .map(|l| {
                            let v = numbers(l);
                            [v[2], v[3], v[4], v[5], v[6], v[1]]
                        })
                        .collect()
                }
                _ => {
                    assert_eq!(lines[0], "# vtk DataFile Version 3.0");
                    assert_eq!(lines[3], "DATASET POLYDATA");
                    let block = |head: &str| {
                        let at = lines.iter().position(|l| l.starts_with(head)).unwrap();
                        lines[at + 1..]
                            .iter()
                            .filter(|l| !l.starts_with("LOOKUP"))
                            .take(n)
                            .map(|l| numbers(l))
                            .collect::<Vec<_>>()
                    };
                    let (p, r, v, w) = (
                        block("POINTS"),
                        block("SCALARS radius"),
                        block("VECTORS velocity"),
                        block("SCALARS omega_z"),
                    );
                    (0..n)
                        .map(|i| [p[i][0], p[i][1], v[i][0], v[i][1], w[i][0], r[i][0]])
                        .collect()
                }
            };
            for (i, r) in rows.iter().enumerate() {
                let want = [
                    fr.x[i],
                    fr.y[i],
                    fr.vx[i],
                    fr.vy[i],
                    fr.omega[i],
                    frames.disks.radius[i],
                ];
                assert_eq!(
                    r.map(f64::to_bits),
                    want.map(f64::to_bits),
                    "{format} frame {k} disk {i}"
                );
            }
        }
    }
    // A range that selects nothing, and a file without snapshots: one line, exit 2.
    let o = grainbox(&[
        "export", &run_s, "--format", "xyz", "--out", "x", "--frames", "20:30",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("selects none of the 9 frames"));
    let plain = dir.path().join("plain.h5");
    run(&plain, &["output.snapshot_every=0"]);
    let o = grainbox(&[
        "export",
        &plain.display().to_string(),
        "--format",
        "vtk",
        "--out",
        "x",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("output.snapshot_every") && err.trim().lines().count() == 1,
        "{err}"
    );
}

/// Decode a GIF into RGB frames.
fn gif_frames(path: &Path) -> Vec<image::RgbImage> {
    use image::AnimationDecoder;
    let f = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    image::codecs::gif::GifDecoder::new(f)
        .unwrap()
        .into_frames()
        .map(|fr| image::DynamicImage::ImageRgba8(fr.unwrap().into_buffer()).into_rgb8())
        .collect()
}

fn near(a: [u8; 3], b: RGBColor, tol: i32) -> bool {
    (0..3).all(|k| (a[k] as i32 - [b.0, b.1, b.2][k] as i32).abs() <= tol)
}

use plotters::style::RGBColor;

/// Whether pixel column `px` is one of the dashed lines at x = 0 and x = W, drawn over disks.
fn on_box_edge(l: &Layout, px: f64) -> bool {
    let col = px as i32;
    let (e0, e1) = (
        l.to_px(0.0, 0.0).0.round() as i32,
        l.to_px(l.width, 0.0).0.round() as i32,
    );
    col == e0 || col == e1 - 1
}

/// A film's frames, decoded: one per snapshot, the layout's size, not blank; in a film of one
/// colour the pixels of disk colour inside the box add up to Σπr² (to 3 %) and every disk's centre
/// shows it; in a film by speed, each disk's centre has the colour of its speed.
#[test]
fn a_film_shows_every_disk_where_and_as_fast_as_it_is() {
    let s = shared();
    let frames = FrameFile::open(&s.run).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (plain, speed) = (dir.path().join("plain.gif"), dir.path().join("speed.gif"));
    let run_s = s.run.display().to_string();
    ok(&[
        "movie",
        &run_s,
        "--out",
        &plain.display().to_string(),
        "--color",
        "none",
        "--quiet",
    ]);
    ok(&[
        "movie",
        &run_s,
        "--out",
        &speed.display().to_string(),
        "--quiet",
    ]);
    let all: Vec<Frame> = (0..frames.len())
        .map(|k| frames.frame(k).unwrap())
        .collect();
    let max = (960, 720);
    let dark = RGBColor(
        (SAND.0 as f64 * 0.45) as u8,
        (SAND.1 as f64 * 0.45) as u8,
        (SAND.2 as f64 * 0.45) as u8,
    );
    let l = Layout::new(
        frames.width,
        frames.height,
        &frames.disks,
        &all,
        Colour::None,
        max,
    );
    let imgs = gif_frames(&plain);
    assert_eq!(imgs.len(), 9);
    let area: f64 = frames
        .disks
        .radius
        .iter()
        .map(|r| std::f64::consts::PI * r * r)
        .sum();
    for (k, (img, fr)) in imgs.iter().zip(&all).enumerate() {
        assert_eq!(img.dimensions(), l.size);
        let mut colours = std::collections::HashSet::new();
        for p in img.pixels() {
            colours.insert(p.0);
        }
        assert!(colours.len() > 8, "frame {k}: {} colours", colours.len());
        let (x0, x1) = (
            l.to_px(0.0, 0.0).0.round() as u32,
            l.to_px(1.0, 0.0).0.round() as u32,
        );
        let count = (x0..x1)
            .flat_map(|i| (l.plot.1 as u32..l.plot.3 as u32).map(move |j| (i, j)))
            .filter(|&(i, j)| {
                let p = img.get_pixel(i, j).0;
                near(p, SAND, 12) || near(p, dark, 12)
            })
            .count() as f64;
        let expect = area * l.scale * l.scale;
        assert!(
            (count / expect - 1.0).abs() < 0.03,
            "frame {k}: {count} disk pixels, Σπr² is {expect} pixels"
        );
        for i in 0..fr.len() {
            let (px, py) = l.to_px(fr.x[i], fr.y[i]);
            if on_box_edge(&l, px) {
                continue;
            }
            let p = img.get_pixel(px as u32, py as u32).0;
            let crowd: Vec<(usize, f64)> = (0..fr.len())
                .filter(|&j| j != i)
                .map(|j| (j, (fr.x[j] - fr.x[i]).hypot(fr.y[j] - fr.y[i]) * l.scale))
                .filter(|&(j, d)| d < frames.disks.radius[j] * l.scale + 2.0)
                .collect();
            assert!(
                near(p, SAND, 12),
                "frame {k} disk {i} at ({px}, {py}) r = {} px: centre pixel {p:?}; near: {crowd:?}",
                frames.disks.radius[i] * l.scale
            );
        }
    }
    let l = Layout::new(
        frames.width,
        frames.height,
        &frames.disks,
        &all,
        Colour::Speed,
        max,
    );
    let scale = Scale::over(Colour::Speed, &all, &frames.disks);
    let imgs = gif_frames(&speed);
    assert_eq!(imgs.len(), 9);
    let (mut right, mut total) = (0, 0);
    for (img, fr) in imgs.iter().zip(&all) {
        let v = Colour::Speed.values(fr, &frames.disks);
        for (i, speed) in v.iter().enumerate() {
            let (px, py) = l.to_px(fr.x[i], fr.y[i]);
            if on_box_edge(&l, px) {
                continue;
            }
            total += 1;
            if near(img.get_pixel(px as u32, py as u32).0, scale.rgb(*speed), 24) {
                right += 1;
            }
        }
    }
    assert!(
        right as f64 >= 0.97 * total as f64,
        "{right} of {total} centres in their speed's colour"
    );
}

/// MP4 goes through ffmpeg: with ffmpeg, a film of every frame at the layout's size (read back by
/// ffprobe); without it on PATH, one line saying how to get it, exit 2, nothing written.
#[test]
fn mp4_goes_through_ffmpeg_or_says_what_is_missing() {
    let s = shared();
    let dir = tempfile::tempdir().unwrap();
    let mp4 = dir.path().join("bed.mp4");
    let run_s = s.run.display().to_string();
    let empty = dir.path().join("empty-path");
    std::fs::create_dir(&empty).unwrap();
    let o = common::bin()
        .env("PATH", &empty)
        .args([
            "movie",
            &run_s,
            "--out",
            &mp4.display().to_string(),
            "--quiet",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("ffmpeg") && err.contains(".gif") && err.trim().lines().count() == 1,
        "{err}"
    );
    assert!(!mp4.exists());
    let o = grainbox(&["movie", &run_s, "--out", "bed.avi"]);
    assert_eq!(o.status.code(), Some(2));

    if !grainbox::study::movie::have_ffmpeg() {
        assert!(
            std::env::var_os("GRAINBOX_REQUIRE_FFMPEG").is_none(),
            "GRAINBOX_REQUIRE_FFMPEG is set and ffmpeg cannot be started"
        );
        eprintln!("skipped the MP4 film: no ffmpeg on this machine");
        return;
    }
    ok(&[
        "movie",
        &run_s,
        "--out",
        &mp4.display().to_string(),
        "--fps",
        "10",
        "--quiet",
    ]);
    let probe = Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-count_frames",
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=width,height,nb_read_frames,codec_name",
            "-of",
            "csv=p=0",
        ])
        .arg(&mp4)
        .output()
        .unwrap();
    let line = String::from_utf8_lossy(&probe.stdout).trim().to_string();
    let frames = FrameFile::open(&s.run).unwrap();
    let all: Vec<Frame> = (0..frames.len())
        .map(|k| frames.frame(k).unwrap())
        .collect();
    let l = Layout::new(
        frames.width,
        frames.height,
        &frames.disks,
        &all,
        Colour::Speed,
        (960, 720),
    );
    assert_eq!(line, format!("h264,{},{},9", l.size.0, l.size.1));
}

/// `plot` of a file with snapshots adds the packing figure (two panels of the film's layout) to
/// the page.
#[test]
fn plot_adds_the_packing_at_rest_and_most_expanded() {
    let s = shared();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("figs");
    let said = ok(&[
        "plot",
        &s.run.display().to_string(),
        "--out",
        &out.display().to_string(),
    ]);
    assert!(said.contains("fig7_packing.png"), "{said}");
    let img = image::open(out.join("fig7_packing.png"))
        .unwrap()
        .into_rgb8();
    let frames = FrameFile::open(&s.run).unwrap();
    let both = [frames.frame(0).unwrap(), frames.frame(1).unwrap()];
    let l = Layout::new(
        frames.width,
        frames.height,
        &frames.disks,
        &both,
        Colour::Speed,
        (420, 760),
    );
    assert_eq!(img.height(), l.size.1);
    assert_eq!(img.width() % 2, 0);
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(html.contains("fig7_packing.png"));
}

/// The real readers: h5py and pyh5md on the run file, OVITO on the XYZ and LAMMPS dump
/// sequences, VTK's legacy reader on the polydata. Skipped where the Python modules are missing
/// unless GRAINBOX_REQUIRE_PY_READERS=1 (CI installs them).
#[test]
fn real_readers_open_every_export_and_the_run_file() {
    let s = shared();
    let dir = tempfile::tempdir().unwrap();
    let run_s = s.run.display().to_string();
    let mut dirs = Vec::new();
    for format in ["xyz", "lammps-dump", "vtk"] {
        let d = dir.path().join(format);
        ok(&[
            "export",
            &run_s,
            "--format",
            format,
            "--out",
            &d.display().to_string(),
            "--quiet",
        ]);
        dirs.push(d.display().to_string());
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/readers/check_readers.py");
    let o = match Command::new("python3")
        .arg(&script)
        .arg(&run_s)
        .args(&dirs)
        .output()
    {
        Ok(o) => o,
        Err(e) => {
            assert!(
                std::env::var_os("GRAINBOX_REQUIRE_PY_READERS").is_none(),
                "python3: {e}"
            );
            eprintln!("skipped: no python3 ({e})");
            return;
        }
    };
    let err = String::from_utf8_lossy(&o.stderr);
    if o.status.code() == Some(77) {
        assert!(
            std::env::var_os("GRAINBOX_REQUIRE_PY_READERS").is_none(),
            "GRAINBOX_REQUIRE_PY_READERS is set: {err}"
        );
        eprintln!("skipped the Python readers: {err}");
        return;
    }
    assert!(o.status.success(), "{err}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("readers ok: 9 frames of 100 disks"));
}
