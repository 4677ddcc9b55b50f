//! Helpers shared by the integration tests.

use std::process::Command;

/// The grainbox binary, ready to run as a child process.
///
/// HDF5 file locking is off in the child: HDF5 opens files without close-on-exec, so a file this
/// test process has open is inherited, lock and all, by any child another test thread spawns at
/// that moment, and that child holds the lock until it exits — after this process has closed the
/// file. A child of ours opening the same file then fails with "unable to lock file" (seen in
/// tests/analysis.rs). The tests never have two writers on one file, so the lock guards nothing
/// here.
pub fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_grainbox"));
    c.env("HDF5_USE_FILE_LOCKING", "FALSE");
    c
}

/// Every dataset of the groups `groups` of a run file, as bits, by path (`series/t`, ...), for
/// bit-for-bit comparisons. Opens plainly, or in SWMR read mode (a writer that died in SWMR mode
/// leaves its file flagged as open for writing).
#[allow(dead_code)] // not every test binary compares files
pub fn dataset_bits(path: &std::path::Path, groups: &[&str]) -> Vec<(String, Vec<u64>)> {
    let f = hdf5::File::open(path)
        .or_else(|_| hdf5::File::open_as(path, hdf5::file::OpenMode::ReadSWMR))
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = Vec::new();
    for g in groups {
        let Ok(grp) = f.group(g) else { continue };
        let mut names = grp.member_names().unwrap();
        names.sort();
        for n in names {
            let v: Vec<f64> = grp.dataset(&n).unwrap().read_raw().unwrap();
            out.push((
                format!("{g}/{n}"),
                v.into_iter().map(f64::to_bits).collect(),
            ));
        }
    }
    out
}

/// What headless Chromium saw of a page at 1280 px width.
#[allow(dead_code)] // only the page tests use it
#[derive(Debug)]
pub struct PageCheck {
    /// `<img>` elements on the page.
    pub images: usize,
    /// `src` of each image that did not load (not complete, or no natural width).
    pub broken: Vec<String>,
    /// The document's scroll width and the window's width, px: wider means a horizontal scroll.
    pub scroll_width: f64,
    /// The window's inner width, px.
    pub inner_width: f64,
    /// Images sticking out of the window to the right.
    pub overflowing: usize,
    /// Smallest computed font size of any element holding text, px.
    pub min_font_px: f64,
    /// Fraction of the screenshot's pixels that are not the background colour.
    pub ink: f64,
}

/// Debian's Chromium, if installed. With `GRAINBOX_REQUIRE_BROWSER=1` (CI) its absence fails
/// the test instead of skipping it.
#[allow(dead_code)]
pub fn chromium() -> Option<std::path::PathBuf> {
    let found = std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .flat_map(|d| ["chromium", "chromium-browser"].map(|n| d.join(n)))
            .find(|p| p.is_file())
    });
    if found.is_none() && std::env::var_os("GRAINBOX_REQUIRE_BROWSER").is_some_and(|v| v == "1") {
        panic!("GRAINBOX_REQUIRE_BROWSER=1 but no chromium on PATH (apt-get install chromium)");
    }
    found
}

/// Open `page` in headless Chromium at 1280 px width: a copy of the page with a probe script
/// reports the images' load state, the layout width and the smallest font (through the dumped
/// DOM), and a screenshot of the page itself measures how much of it is not blank. `None` when
/// no Chromium is installed (see [`chromium`]).
#[allow(dead_code)]
pub fn check_page(page: &std::path::Path) -> Option<PageCheck> {
    let chrome = chromium()?;
    let html = std::fs::read_to_string(page).unwrap_or_else(|e| panic!("{}: {e}", page.display()));
    const PROBE: &str = r#"<script>
window.addEventListener('load', () => {
  const imgs = [...document.images];
  const broken = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.getAttribute('src'));
  let font = 1e9;
  for (const el of document.body.querySelectorAll('*')) {
    if ([...el.childNodes].some(n => n.nodeType === 3 && n.textContent.trim())) {
      font = Math.min(font, parseFloat(getComputedStyle(el).fontSize));
    }
  }
  const over = imgs.filter(i => i.getBoundingClientRect().right > window.innerWidth + 1).length;
  document.body.setAttribute('data-probe', ['images=' + imgs.length, 'broken=' + broken.join('|'),
    'scroll=' + document.documentElement.scrollWidth, 'inner=' + window.innerWidth,
    'over=' + over, 'font=' + font].join(';'));
});
</script>"#;
    let probe = page.with_file_name(".probe.html");
    std::fs::write(
        &probe,
        html.replacen("</body>", &format!("{PROBE}</body>"), 1),
    )
    .unwrap();
    let headless = |extra: &[&str], target: &std::path::Path| {
        let o = std::process::Command::new(&chrome)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--hide-scrollbars",
                "--allow-file-access-from-files",
                "--virtual-time-budget=20000",
            ])
            .args(extra)
            .arg(format!("file://{}", target.display()))
            .output()
            .expect("chromium starts");
        assert!(
            o.status.success(),
            "chromium on {}: {}",
            target.display(),
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let dom = headless(&["--window-size=1280,900", "--dump-dom"], &probe);
    std::fs::remove_file(&probe).ok();
    let attr = dom
        .split("data-probe=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .unwrap_or_else(|| panic!("{}: the probe did not run:\n{dom}", page.display()));
    let field = |k: &str| -> String {
        attr.split(';')
            .find_map(|kv| kv.strip_prefix(&format!("{k}=")))
            .unwrap_or("")
            .to_string()
    };
    let num = |k: &str| field(k).parse::<f64>().unwrap_or(f64::NAN);
    let shot = page.with_file_name(".screenshot.png");
    headless(
        &[
            "--window-size=1280,1600",
            &format!("--screenshot={}", shot.display()),
        ],
        page,
    );
    let img = image::open(&shot)
        .unwrap_or_else(|e| panic!("{}: {e}", shot.display()))
        .to_rgb8();
    std::fs::remove_file(&shot).ok();
    let bg = *img.get_pixel(0, 0);
    let ink = img.pixels().filter(|p| **p != bg).count() as f64 / img.pixels().len() as f64;
    Some(PageCheck {
        images: num("images") as usize,
        broken: field("broken")
            .split('|')
            .filter(|s| !s.is_empty())
            .map(str::to_string)
            .collect(),
        scroll_width: num("scroll"),
        inner_width: num("inner"),
        overflowing: num("over") as usize,
        min_font_px: num("font"),
        ink,
    })
}

/// Assert what a reader needs of a page at 1280 px: every image loaded, nothing wider than the
/// window, text of at least 12 px, and a screenshot that is not blank. Skips (with a line) when
/// no Chromium is installed and `GRAINBOX_REQUIRE_BROWSER` is not 1.
#[allow(dead_code)]
pub fn assert_page_reads(page: &std::path::Path, min_images: usize) {
    let Some(c) = check_page(page) else {
        eprintln!(
            "skipped the browser check of {}: no chromium",
            page.display()
        );
        return;
    };
    let p = page.display();
    assert!(c.images >= min_images, "{p}: {c:?}");
    assert!(c.broken.is_empty(), "{p}: broken images {:?}", c.broken);
    assert!(
        c.scroll_width <= c.inner_width && c.inner_width >= 1200.0,
        "{p}: wider than the window: {c:?}"
    );
    assert_eq!(c.overflowing, 0, "{p}: {c:?}");
    assert!(c.min_font_px >= 12.0, "{p}: text smaller than 12 px: {c:?}");
    assert!(c.ink > 0.02, "{p}: the screenshot is blank: {c:?}");
}

/// configs/quick.toml with `sets` (`KEY=VALUE`), or the one-line refusal.
#[allow(dead_code)] // the scene tests use it
pub fn quick(sets: &[&str]) -> Result<grainbox::scene::config::Scene, String> {
    let cfg = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/quick.toml");
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    grainbox::scene::config::Scene::load(&cfg, &sets).map_err(|e| e.to_string())
}

/// The work–energy balance of `scene` (tests/stress.rs's protocol): relaxed 0.2 s, driven
/// 0.05 s, then the ledger over `steps` steps, `each` called after every one. Returns the
/// ledger and the residual W − D − F − ΔE, erg.
#[allow(dead_code)] // the scene tests use it
pub fn ledger_balance(
    scene: &grainbox::scene::config::Scene,
    steps: u64,
    mut each: impl FnMut(&grainbox::engine::step::Simulation),
) -> (grainbox::engine::energy::Ledger, f64) {
    let mut sim = grainbox::run::protocol::build(scene).unwrap();
    let dt = scene.run.dt;
    for _ in 0..(0.2 / dt).round() as u64 {
        sim.step();
    }
    sim.start_drive();
    for _ in 0..(0.05 / dt).round() as u64 {
        sim.step();
    }
    sim.keep_ledger();
    let e0 = sim.energy().total();
    for _ in 0..steps {
        sim.step();
        each(&sim);
    }
    assert!(sim.trouble().is_none(), "{:?}", sim.trouble());
    let l = sim.ledger().copied().unwrap();
    let residual = l.plate_work - l.damping - l.friction - (sim.energy().total() - e0);
    eprintln!(
        "plate and wall work {:.4e} erg, damping {:.4e}, friction {:.4e}, residual {:+.2e} W",
        l.plate_work,
        l.damping,
        l.friction,
        residual / l.plate_work
    );
    (l, residual)
}
